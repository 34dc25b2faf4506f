"""Progress bars: tqdm's notebook widget where ipywidgets is installed, its text bar elsewhere.

`tqdm.auto` picks the widget inside Jupyter and, without ipywidgets, warns ("IProgress not
found") on every bar and falls back to text; this picks the text bar up front instead, so a
notebook without ipywidgets shows the bars and no warning.
"""

import importlib.util


def progress_bar(*args, **kwargs):
    """A tqdm progress bar (same arguments as `tqdm.tqdm`)."""
    if importlib.util.find_spec("ipywidgets") is not None:
        from tqdm.auto import tqdm
    else:
        from tqdm.std import tqdm
    return tqdm(*args, **kwargs)
