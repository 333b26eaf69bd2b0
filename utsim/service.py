"""The life every participant of a run shares, written once.

A participant (the medium, the recorder, an agent host) checks its name, opens its zenoh
session with SIGTERM taken as Ctrl-C, asks the world to admit it, reads the world's
scenario, serves, and closes the session whatever happened. Each one's `main()` is
:func:`participate` with its own `serve`. The world and the view, which join nobody, open and
close their session the same way (:func:`service_session`).

Exit codes: what `serve` returns (0: the run ended), or EXIT_INTERRUPTED after Ctrl-C or
SIGTERM. A failure is raised as a UtsimError (an OSError while serving, such as a file that
cannot be written, as a ServiceError naming the service), which the command line prints as one
line and exit code 2; ListenerTaken has its own code, so `utsim run` starts the service again
on other ports.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import zenoh

from utsim.errors import UtsimError
from utsim.keys import Keys, check_name
from utsim.messages import JoinReply
from utsim.participant import join
from utsim.scenario import Scenario, loads
from utsim.signals import sigterm_as_interrupt
from utsim.zconfig import ZenohOptions, open_session

log = logging.getLogger(__name__)

EXIT_INTERRUPTED = 130
"""The exit code after Ctrl-C or SIGTERM (128 + SIGINT, as shells report an interrupted program)."""


WORLD_GONE_GRACE_S = 2.0
"""How long a participant waits, once the world's token went, for the RunEnd that may trail it."""


def ended_after_goodbye(take: Callable[[float], object | None], is_end: Callable[[object | None], bool]) -> bool:
    """Once the world is gone: whether the run's RunEnd follows within WORLD_GONE_GRACE_S (the run then ended
    as it should), `take(timeout_s)` giving the participant's next input or None."""
    return is_end(take(WORLD_GONE_GRACE_S))


class ServiceError(UtsimError):
    """A service could not go on (an OSError while serving), named."""


@dataclass(frozen=True)
class Joined:
    """What a participant has once the world admitted it."""

    session: zenoh.Session
    keys: Keys
    reply: JoinReply
    scenario: Scenario
    """The world's scenario, as the world sent it (the run's tick is `reply.step_ns`)."""


@contextmanager
def service_session(what: str, zenoh_options: ZenohOptions) -> Iterator[zenoh.Session]:
    """The zenoh session of the service `what` (every service's, the world's and the view's too), closed
    whatever happens in it; an OSError opening it or while serving is raised as a ServiceError naming `what`."""
    try:
        session = open_session(zenoh_options)
    except OSError as exc:
        raise ServiceError(f"{what}: {exc}") from exc
    try:
        yield session
    except OSError as exc:
        raise ServiceError(f"{what}: {exc}") from exc
    finally:
        session.close()


def participate(role: str, name: str, run_id: str, zenoh_options: ZenohOptions, serve: Callable[[Joined], int], *,
                join_timeout_s: float, share_index: int = 0, share_count: int = 0) -> int:
    """Join run `run_id` as `role`/`name` and `serve` it; the exit code (see the module)."""
    what = f"{role} {name}"
    check_name(f"{role} name", name)
    keys = Keys(run_id)
    try:
        with sigterm_as_interrupt(), service_session(what, zenoh_options) as session:
            reply = join(session, keys, role, name, share_index=share_index, share_count=share_count,
                         timeout_s=join_timeout_s)
            scenario = loads(reply.scenario_xml, reply.scenario_name or "<scenario>")
            return serve(Joined(session, keys, reply, scenario))
    except KeyboardInterrupt:
        log.info("%s interrupted", what)
        return EXIT_INTERRUPTED
