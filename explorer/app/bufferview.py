"""What the buffer view shows: ``buffer_view(frame, name, vrange) -> BufferView``.

The page's range boxes always show the range the picture was made with: with "auto range" on,
the range comes from the buffer itself (``auto_range``: depth min..max over the covered pixels,
coverage 0..max, position over its bounding box, a term 0..its largest value); a buffer whose
range is within rounding of one value shows as that constant (``BufferView.constant``). The
mapping lives in the engine (``pipeline.view``, NumPy only) so that ``Frame.show`` in a notebook
draws exactly the pictures this view shows; this module is its name for the app.
"""
from __future__ import annotations

from pipeline.view import RANGED, BufferView, auto_range, buffer_view, has_range

__all__ = ["RANGED", "BufferView", "auto_range", "buffer_view", "has_range"]
