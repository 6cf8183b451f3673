"""The fluid stepper a run gets: the CPU's, or the GPU's when ``physics.backend: cuda`` (with
the checks that say, by name, what is missing for it), alone or as one run of a batch that
steps together on the GPU."""

from __future__ import annotations

from ..errors import ConfigError
from ..physics.particles import ParticleState
from ..physics.stepper import FluidStepper, Stepper
from ..scene.build import fluid_constants
from ..scene.schema import Backend, SceneConfig


def make_stepper(config: SceneConfig, state: ParticleState, batch=None) -> Stepper:
    """The fluid stepper that ``physics.backend`` names, over ``state``: the CPU's
    :class:`FluidStepper`, or the GPU's :class:`surfview.physics.cuda.CudaFluidStepper`
    (ConfigError naming the key and the fix when numba-cuda or a GPU is missing), as one run of
    ``batch`` (a :class:`surfview.physics.cuda.CudaBatch`) when one is given."""
    constants = fluid_constants(config)
    if config.physics.backend == Backend.CPU:
        if batch is not None:
            raise ConfigError("a batch of runs needs physics.backend = cuda (it is cpu); "
                              "run the runs one by one, or set physics.backend = cuda")
        return FluidStepper(state, constants, config.domain.min, config.domain.max)
    check_cuda_backend()
    from ..physics.cuda import CudaFluidStepper

    return CudaFluidStepper(state, constants, config.domain.min, config.domain.max, batch=batch)


def new_batch():
    """An empty :class:`surfview.physics.cuda.CudaBatch`: runs of one scene made with
    it (``Simulation(config, batch=...)``) step together on the GPU once it is sealed."""
    from ..physics.cuda import CudaBatch

    return CudaBatch()


def check_cuda_backend() -> None:
    """ConfigError unless numba-cuda is installed and a GPU (or its simulator) is at hand."""
    try:
        from numba import cuda
    except ImportError as err:  # pragma: no cover - numba always has a cuda module
        raise ConfigError(f"physics.backend = cuda: {err}") from err
    try:
        import numba_cuda  # noqa: F401
    except ImportError as err:
        raise ConfigError(
            "physics.backend = cuda needs numba-cuda, which is not installed: "
            "pip install -e '.[cuda]' (or use physics.backend = cpu)") from err
    if not cuda.is_available():
        raise ConfigError(
            "physics.backend = cuda: no CUDA GPU is available here (numba.cuda.is_available() "
            "is False); use physics.backend = cpu, or set NUMBA_ENABLE_CUDASIM=1 to run the "
            "kernels in numba-cuda's simulator (on the CPU, slowly)")
