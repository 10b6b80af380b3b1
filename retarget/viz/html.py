"""Offline HTML: one file holding MeshCat's viewer (three.js bundle) and the scene's commands.

meshcat-python's own ``static_html()`` needs a running server and replays the
commands through asynchronous ``fetch`` calls, whose order is not guaranteed.
Here the commands are msgpack-encoded, embedded as base64 strings and replayed
synchronously, in order, as soon as the page loads; nothing is fetched.
Opening ``scene.html#t=1.5`` shows the animation paused at 1.5 s.
"""

from __future__ import annotations

import base64
import html as html_escape
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any


def viewer_js() -> str:
    """MeshCat's bundled viewer (``main.min.js``) shipped inside the meshcat package."""
    import meshcat

    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


def encode_commands(commands: Iterable[dict[str, Any]]) -> list[str]:
    """Each command as base64 of its msgpack bytes (what the viewer's websocket receives).

    Floats are packed in single precision: three.js keeps them as float32
    anyway (0.1 mm at 1 km), and it halves the file.
    """
    import umsgpack

    return [base64.b64encode(umsgpack.packb(cmd, force_float_precision="single")).decode("ascii")
            for cmd in commands]


_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#legend {{ position: absolute; left: 8px; bottom: 8px; padding: 6px 10px; font: 13px sans-serif;
  color: #fff; background: rgba(0, 0, 0, 0.45); border-radius: 4px; pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="legend"><b>{title}</b>{legend}</div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = {commands};
  for (var c = 0; c < commands.length; c++) {{
    var raw = atob(commands[c]);
    var bytes = new Uint8Array(raw.length);
    for (var i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
    viewer.handle_command_bytearray(bytes);
  }}
  document.body.setAttribute("data-commands-replayed", String(commands.length));
  // "scene.html#t=1.5" opens paused at 1.5 s (shareable moments, deterministic screenshots).
  var m = /[#&]t=([0-9.]+)/.exec(window.location.hash);
  if (m && viewer.animator && viewer.animator.actions.length) {{
    viewer.animator.pause();
    viewer.animator.seek(parseFloat(m[1]));
  }}
}})();
</script>
</body>
</html>
"""


def scene_html(commands: Sequence[dict[str, Any]], *, title: str = "QTrobot motion",
               legend: Sequence[str] = ()) -> str:
    """A self-contained HTML page replaying ``commands`` in MeshCat's viewer."""
    items = "".join(f"<br>{html_escape.escape(line)}" for line in legend)
    return _TEMPLATE.format(
        title=html_escape.escape(title),
        legend=items,
        viewer_js=viewer_js().replace("</script", "<\\/script"),
        commands=json.dumps(encode_commands(commands)),
    )
