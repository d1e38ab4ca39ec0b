"""ROS-free crowd simulation: scenarios, ORCA crowd with beep reaction, reward, gymnasium env."""
from .config import EnvConfig
from .world import COLLISION, SUCCESS, TIMEOUT, EpisodeMetrics, StepResult, World

__all__ = ["EnvConfig", "World", "StepResult", "EpisodeMetrics", "SUCCESS", "COLLISION", "TIMEOUT"]
