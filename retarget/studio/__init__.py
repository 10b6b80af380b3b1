"""``retarget studio``: a local web application for authoring robot motions in the browser.

Modules: :mod:`.paths` (allowed roots, safe path resolution), :mod:`.jobs` (background
work with polled progress), :mod:`.session` (per-tab authoring state on top of the
library's public functions), :mod:`.payloads` (scene and plot JSON), :mod:`.app`
(the Starlette application: token, Host/Origin checks, size limits, JSON API) and
:mod:`.server` (uvicorn, browser). The page is plain JavaScript modules in ``static/``
and MeshCat's own three.js bundle from the installed ``meshcat`` package.
"""
