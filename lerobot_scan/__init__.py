"""LeRobot plugin of the SCAN project: demo-conditioned policies (SCAN and the baselines) and the ``scan`` env
config. :func:`register` imports every config, which registers it with LeRobot (``--policy.type=scan``,
``--env.type=scan``); LeRobot's plugin discovery calls it through :mod:`lerobot_policy_scan`.

The configs are imported on first use (``lerobot_scan.ScanConfig``), not with the package, so the protocol
commands' pre-flight checks answer before torch and LeRobot are loaded."""

from importlib import import_module
from typing import Any

_CONFIGS = {
    "BCConfig": "lerobot_scan.policies.bc",
    "MetaBCConfig": "lerobot_scan.policies.metabc",
    "ScanConfig": "lerobot_scan.policies.scan",
    "TANetConfig": "lerobot_scan.policies.tanet",
    "TaskEmbConfig": "lerobot_scan.policies.taskemb",
    "ScanEnvConfig": "lerobot_scan.envs",
}
__all__ = [*_CONFIGS, "register"]


def register() -> None:
    """Register every policy config and the ``scan`` env config with LeRobot (idempotent)."""
    for module in dict.fromkeys(_CONFIGS.values()):
        import_module(module)


def __getattr__(name: str) -> Any:
    if name in _CONFIGS:
        return getattr(import_module(_CONFIGS[name]), name)
    raise AttributeError(f"module 'lerobot_scan' has no attribute {name!r}")
