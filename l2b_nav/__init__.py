"""l2b_nav: L2B (Learning to Balance, IROS 2020) crowd-aware navigation, with a ROS 2 face."""
from pathlib import Path

__version__ = "0.1.0"
PACKAGE_DIR = Path(__file__).resolve().parent


def _register() -> None:
    import gymnasium

    if "l2b_nav/CrowdNav-v0" not in gymnasium.registry:
        gymnasium.register(id="l2b_nav/CrowdNav-v0", entry_point="l2b_nav.sim.env:CrowdNavEnv",
                           max_episode_steps=None)


try:
    _register()
except ImportError:  # gymnasium missing: the ROS nodes do not need it
    pass
