"""What a simulating program sets up once (`sim.runtime`)."""

from __future__ import annotations

import json
import subprocess
import sys


def test_one_blas_thread_holds_for_a_blas_loaded_after_the_set_up() -> None:
    """In a fresh process the set-up runs before scipy.linalg is imported (a worker's
    order): every BLAS the process then has runs one thread, scipy's own OpenBLAS too."""
    program = (
        "import json\n"
        "from gaintune.sim.runtime import limit_blas_threads\n"
        "limit_blas_threads()\n"
        "import scipy.linalg\n"
        "from threadpoolctl import threadpool_info\n"
        "print(json.dumps([(i['filepath'], i['num_threads']) for i in threadpool_info()"
        " if i['user_api'] == 'blas']))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, check=True
    ).stdout
    libraries = json.loads(out)
    assert any("scipy" in path for path, _ in libraries), libraries
    assert all(threads == 1 for _, threads in libraries), libraries
