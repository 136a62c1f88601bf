"""Import shim so LeRobot's plugin discovery (distribution names starting with ``lerobot_policy_``) finds
the SCAN policies and the ``scan`` env config; the code lives in :mod:`lerobot_scan`. Inside
``lerobot-train`` it also lets a policy ask for batches of one task (:mod:`lerobot_scan.task_batches`), and it
gives LeRobot's dataset its upstream fix of multi-frame queries (:mod:`lerobot_scan.column_queries`)."""

from lerobot_scan import column_queries, register, task_batches

register()
task_batches.install()
column_queries.install()
