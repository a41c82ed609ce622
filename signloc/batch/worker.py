"""What a worker process of a batch's cluster is set up with (a Dask worker plugin)."""

from __future__ import annotations

from typing import Any

from distributed import WorkerPlugin


class OneThread(WorkerPlugin):
    """Each worker process computes on one thread: OpenCV's own pool (one thread per core by
    default, whatever OMP_NUM_THREADS says) would make every worker contend for all cores.
    BLAS/OpenMP get one thread from the nanny (``distributed.nanny.pre-spawn-environ``) and
    onnxruntime from ``[text_spotter] threads = 1`` (no intra-op pool, nothing spins)."""

    def setup(self, worker: Any) -> None:
        try:
            import cv2
        except ImportError:  # pragma: no cover - cv2 is a dependency
            return
        cv2.setNumThreads(1)
