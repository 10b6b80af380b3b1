"""The Dask worker plugin that sets a worker up once, when it starts (imports ``distributed``)."""

from __future__ import annotations

import logging
from typing import Any

from distributed import WorkerPlugin

from retarget.batch.tasks import warm

log = logging.getLogger(__name__)


class WarmUp(WorkerPlugin):
    """Load the robot model, collision model and mapping modules on every worker as it joins
    (also on a worker the nanny restarted), so no task pays for them."""

    def __init__(self, profile: Any = None) -> None:
        self.profile = profile

    def setup(self, worker: Any) -> None:

        try:
            warm(self.profile)
        except Exception as exc:  # noqa: BLE001 - each task then reports the same problem for its file
            log.warning("retarget: could not set this worker up (%s); its tasks will report it", exc)
