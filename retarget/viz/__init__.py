"""Seeing motions: MeshCat scenes (live and offline HTML), matplotlib figures, reports.

Modules (all import their heavy packages lazily):

- :mod:`retarget.viz.shapes`: robot geometry read from the URDF (visual and collision).
- :mod:`retarget.viz.animation`: uniform resampling of motions and skeletons for playback.
- :mod:`retarget.viz.scene`: builds the MeshCat command stream (robot(s), skeleton, collisions).
- :mod:`retarget.viz.html`: self-contained offline HTML from a command stream.
- :mod:`retarget.viz.figures`: paper-style figures (joint angles, Fig. 4, Fig. 5, clearance, bars).
- :mod:`retarget.viz.report`: parallel comparison over many files and ``report.md``/``report.json``.
- :mod:`retarget.viz.browser`: headless Chromium screenshots of offline scenes.
"""
