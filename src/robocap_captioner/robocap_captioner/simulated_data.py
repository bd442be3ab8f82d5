"""Episodes made by the simulator for `train/evaluate --generate` and `verify_bundle`: the captioner's only use of
robocap_sim (imported here, when asked for, so that training from datasets and bags needs no simulator)."""

from pathlib import Path

from robocap_data.dataset import Dataset, load_dataset


class SimulatorMissing(RuntimeError):
    """robocap_sim (and pybullet) is not installed."""


def simulate_dataset(out: Path, episodes: int, seed: int, progress: bool, mode: str = "isolated") -> Dataset:
    """Simulate `episodes` episodes with generator seed `seed` into `out` (replaced if it holds a dataset), and load
    them; `mode` is the generator's (isolated episodes, or segments closed in continuous runs: stream). ValueError for
    a bad episode count (from GeneratorConfig), SimulatorMissing without the simulator."""
    try:
        from robocap_sim.generate_dataset import GeneratorConfig, generate
    except ImportError as exc:
        raise SimulatorMissing(f"needs the simulator (robocap_sim with pybullet: {exc}); pass --dataset or --bag "
                               "instead") from None
    generate(out, GeneratorConfig(episodes=episodes, seed=seed, mode=mode), overwrite=True, progress=progress)
    return load_dataset(out)
