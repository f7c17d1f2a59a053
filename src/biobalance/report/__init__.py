"""How results appear: figures, tables, report text and animations.

- :mod:`.format`      the one Markdown cell formatter (``fmt``, ``sig``), rows as CSV text
- :mod:`.figures`     what every figure shares (the joints' colours, pyplot, the PNG writer)
                      and the paper's style (``trajectory.png``, Fig. 3, ankle torque)
- :mod:`.animation`   a run folder as a GIF or MP4
"""

__all__: list[str] = []
