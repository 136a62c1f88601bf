"""Import shim so LeRobot's plugin discovery (distribution names starting with ``lerobot_policy_``) finds
the SCAN policies and the ``scan`` env config; the code lives in :mod:`lerobot_scan`."""

from lerobot_scan import register

register()
