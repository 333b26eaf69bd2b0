"""Each service's configuration and its command line, written once in both directions.

`utsim world|agents|medium|uspace|recorder|view` read their options into the service's config
(``*_config(args)``); `utsim run` starts each service as a child process with the command line
of the config it wants (``*_args(config)``). tests/test_service_args.py holds the two as each
other's inverse, so the options and what `utsim run` passes cannot drift apart.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import fields
from typing import Any

from agents.config import AgentHostConfig
from agents.mavlink.config import MavlinkConfig, signing_key
from medium.config import MediumConfig
from recorder.config import RecorderConfig
from uspace.config import UspaceConfig
from viewer.config import ViewerConfig
from world.config import WorldConfig


def _default(config_type: type, name: str) -> Any:
    field = next(f for f in fields(config_type) if f.name == name)
    return field.default


def _options(config: object, options: list[tuple[str, str]]) -> list[str]:
    """`--option value` for each (field, option) whose value is not the config type's default."""
    out: list[str] = []
    for name, option in options:
        value = getattr(config, name)
        if value is not None and value != _default(type(config), name):
            out += [option, repr(value) if isinstance(value, float) else str(value)]
    return out


def world_config(args: argparse.Namespace) -> WorldConfig:
    return WorldConfig(scenario_path=args.scenario, run_id=args.run_id, seed=args.seed, until_s=args.until,
                       control_period_s=args.control_period, realtime=args.realtime or args.speed is not None,
                       speed=args.speed or 1.0, pace=args.pace, expect=tuple(args.expect), answer_timeout_s=args.timeout,
                       start_timeout_s=args.start_timeout, stats_path=args.stats, progress_path=args.progress)


def world_args(config: WorldConfig) -> list[str]:
    out = ["world", config.scenario_path, "--run-id", config.run_id]
    for role, count in config.expect:
        out += ["--expect", f"{role}:{count}"]
    out += _options(config, [("seed", "--seed"), ("until_s", "--until"), ("control_period_s", "--control-period"),
                             ("answer_timeout_s", "--timeout"), ("start_timeout_s", "--start-timeout"),
                             ("stats_path", "--stats"), ("progress_path", "--progress"),
                             ("pace", "--pace")])
    if config.realtime:
        out += ["--speed", repr(config.speed)]
    return out


def mavlink_config(args: argparse.Namespace) -> MavlinkConfig:
    return MavlinkConfig(select=args.mavlink, target_host=args.mavlink_target, server_port=args.mavlink_server,
                         bind_host=args.mavlink_bind, base_port=args.mavlink_base_port, gcs_port=args.mavlink_gcs_port,
                         key=signing_key(args.mavlink_key) if args.mavlink_key else None)


def mavlink_args(config: MavlinkConfig) -> list[str]:
    """The MAVLink options of `utsim agents` (and `utsim run`); none for no vehicles."""
    if not config.enabled:
        return []
    out = ["--mavlink", config.select, *_options(config, [
        ("target_host", "--mavlink-target"), ("base_port", "--mavlink-base-port"), ("gcs_port", "--mavlink-gcs-port"),
        ("server_port", "--mavlink-server"), ("bind_host", "--mavlink-bind")])]
    if config.key is not None:
        out += ["--mavlink-key", config.key.hex()]  # the key itself: 64 hex digits
    return out


def agents_config(args: argparse.Namespace) -> AgentHostConfig:
    index, count = args.share or (0, 0)
    return AgentHostConfig(run_id=args.run_id, name=args.name, share_index=index, share_count=count,
                           join_timeout_s=args.join_timeout, mavlink=mavlink_config(args),
                           mavlink_ports_file=args.mavlink_ports_file, stats_path=args.stats, avoid=args.avoid)


def agents_args(config: AgentHostConfig) -> list[str]:
    out = ["agents", "--run-id", config.run_id]
    if config.share_count:
        out += ["--share", f"{config.share_index}/{config.share_count}"]
    return [*out, *_options(config, [("name", "--name"), ("join_timeout_s", "--join-timeout"),
                                     ("mavlink_ports_file", "--mavlink-ports-file"), ("stats_path", "--stats"),
                                     ("avoid", "--avoid")]), *mavlink_args(config.mavlink)]


def medium_config(args: argparse.Namespace) -> MediumConfig:
    return MediumConfig(run_id=args.run_id, name=args.name, join_timeout_s=args.join_timeout, stats_path=args.stats)


def medium_args(config: MediumConfig) -> list[str]:
    return ["medium", "--run-id", config.run_id, *_options(config, [
        ("name", "--name"), ("join_timeout_s", "--join-timeout"), ("stats_path", "--stats")])]


def uspace_config(args: argparse.Namespace) -> UspaceConfig:
    return UspaceConfig(run_id=args.run_id, name=args.name, join_timeout_s=args.join_timeout, stats_path=args.stats)


def uspace_args(config: UspaceConfig) -> list[str]:
    return ["uspace", "--run-id", config.run_id, *_options(config, [
        ("name", "--name"), ("join_timeout_s", "--join-timeout"), ("stats_path", "--stats")])]


def recorder_config(args: argparse.Namespace) -> RecorderConfig:
    return RecorderConfig(run_id=args.run_id, out_path=args.out, name=args.name, join_timeout_s=args.join_timeout,
                          command_line=tuple(sys.argv), stats_path=args.stats,
                          zstd_level=RecorderConfig.zstd_level if args.zstd_level is None else args.zstd_level)


def recorder_args(config: RecorderConfig) -> list[str]:
    """(Its command line is the process's own: `command_line` is not passed.)"""
    return ["recorder", "--run-id", config.run_id, "--out", config.out_path, *_options(config, [
        ("name", "--name"), ("join_timeout_s", "--join-timeout"), ("stats_path", "--stats"),
        ("zstd_level", "--zstd-level")])]


def viewer_config(args: argparse.Namespace) -> ViewerConfig:
    return ViewerConfig(run_id=args.run_id, host=args.host, port=args.port, foxglove_port=args.foxglove_port,
                        max_rate_hz=args.rate, scenario_path=args.scenario, join_timeout_s=args.join_timeout,
                        exit_on_end=args.exit_on_end)


def viewer_args(config: ViewerConfig) -> list[str]:
    out = ["view", *_options(config, [
        ("run_id", "--run-id"), ("host", "--host"), ("port", "--port"), ("foxglove_port", "--foxglove-port"),
        ("max_rate_hz", "--rate"), ("scenario_path", "--scenario"), ("join_timeout_s", "--join-timeout")])]
    return [*out, "--exit-on-end"] if config.exit_on_end else out
