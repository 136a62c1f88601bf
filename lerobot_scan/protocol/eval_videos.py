"""`lerobot-eval` with the number of rollout videos per environment as a flag:
``python -m lerobot_scan.protocol.eval_videos --videos-per-env=N <lerobot-eval flags>``.

LeRobot 0.6.1's `eval_main` fixes ``max_episodes_rendered = 10``: the first 10 trials of every environment are
rendered and encoded, although `eval_policy_all` takes any number. In the state track those frames were more
than half of a meta-test's time (`benchmarks/eval.py`: 18.8 of 34.6 s), so `scan-fewshot-eval` runs
`lerobot-eval` through this and records a few videos per environment unless asked for more. Everything else
is LeRobot's own `lerobot-eval`, flag for flag.

It also skips draccus' search of every config class's source for its fields' help text unless ``-h`` or
``--help`` is on the command line: that search is most of the ~1.1 s `lerobot-eval` spends parsing its
flags (`benchmarks/eval.py`), paid once per process, and the text is only printed by ``--help``.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager

FLAG = "--videos-per-env="
LEROBOT_DEFAULT = 10


@contextmanager
def videos_per_env(videos: int) -> Iterator[None]:
    """Within the block, `lerobot-eval` renders the first ``videos`` trials of each environment."""
    if videos < 0:
        raise ValueError(f"videos per environment must be >= 0, not {videos}")
    import lerobot.scripts.lerobot_eval as lerobot_eval

    original = lerobot_eval.eval_policy_all

    def eval_policy_all(*args, **kwargs):  # eval_main passes max_episodes_rendered by keyword
        return original(*args, **{**kwargs, "max_episodes_rendered": videos})

    lerobot_eval.eval_policy_all = eval_policy_all
    try:
        yield
    finally:
        lerobot_eval.eval_policy_all = original


@contextmanager
def help_text_only_for_help(argv: list[str]) -> Iterator[None]:
    """Within the block, draccus reads the fields' help text from source only if ``argv`` asks for help."""
    if "-h" in argv or "--help" in argv:
        yield
        return
    from draccus.wrappers import docstring

    original = docstring.get_attribute_docstring
    docstring.get_attribute_docstring = lambda *_: docstring.AttributeDocString()
    try:
        yield
    finally:
        docstring.get_attribute_docstring = original


@contextmanager
def as_scan_eval(videos: int, argv: list[str]) -> Iterator[None]:
    """`lerobot-eval` as `scan-fewshot-eval` runs it: ``videos`` per environment, help text on demand."""
    with videos_per_env(videos), help_text_only_for_help(argv):
        yield


def split_flag(argv: list[str]) -> tuple[int, list[str]]:
    """The videos per environment (LeRobot's 10 if not given) and the flags left for `lerobot-eval`."""
    videos, rest = LEROBOT_DEFAULT, []
    for arg in argv:
        if arg.startswith(FLAG):
            value = arg[len(FLAG) :]
            if not value.isdigit():
                raise SystemExit(f"eval_videos: error: {FLAG}N takes a count >= 0, not {value!r}")
            videos = int(value)
        else:
            rest.append(arg)
    return videos, rest


def main() -> None:
    import lerobot.scripts.lerobot_eval as lerobot_eval

    videos, rest = split_flag(sys.argv[1:])
    sys.argv = ["lerobot-eval", *rest]
    with as_scan_eval(videos, rest):
        lerobot_eval.main()


if __name__ == "__main__":
    main()
