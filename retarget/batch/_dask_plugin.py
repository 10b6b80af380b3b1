"""The Dask worker plugin that sets a worker up once, when it starts (imports ``distributed``)."""

from __future__ import annotations

from typing import Any

from distributed import WorkerPlugin


class WarmUp(WorkerPlugin):
    """Load the robot model, collision model and mapping modules on every worker as it joins
    (also on a worker the nanny restarted), so no task pays for them."""

    def __init__(self, profile: Any = None) -> None:
        self.profile = profile

    def setup(self, worker: Any) -> None:
        from retarget.batch.tasks import warm

        warm(self.profile)
