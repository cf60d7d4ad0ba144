"""All parameters of ``hums_node``: schema, validation, docs table (no ROS imports).

:data:`HUMS_PARAMETERS` is the node's schema (:class:`rotor_sim.param_schema.ParamSpec`):
``hums_node`` declares exactly these, with ROS descriptors built by
:func:`rotor_sim.ros.params.descriptor_for`, checks every start-up and runtime value with
:func:`validate_hums_parameters` and builds its monitor from :func:`hums_config`; the
``hums_node`` table of ``docs/parameters.md`` is rendered from it
(:mod:`rotor_hums.param_docs`). The monitor's defaults are those of
:class:`~rotor_hums.hums_config.HumsConfig`, :class:`~rotor_hums.harmonic_fit.FitSettings` and
:class:`~rotor_hums.isolation_types.IsolationSettings`; the flight-condition defaults and ranges
are :class:`rotor_sim.flight.FlightCondition`'s (the sim's own).
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rotor_sim.flight import ADVANCE_RATIO_RANGE, CT_SIGMA_RANGE
from rotor_sim.param_schema import (
    RCLPY_BUILTIN_PARAMETERS,
    ParamSpec,
    markdown_table,
    schema_values,
)
from rotor_sim.wire import DATA_QOS_DEPTH

from .harmonic_fit import FitSettings
from .hums_config import BASELINE_MODES, HumsConfig
from .isolation_types import IsolationSettings

_CFG, _FIT, _ISO = HumsConfig(), FitSettings(), IsolationSettings()
_CHANGES = "immediate; the averaging restarts"

HUMS_PARAMETERS = [
    ParamSpec("average_revs", "integer", _CFG.average_revs,
              "revolutions averaged (complex phasors) for each verdict", range=(1, 4096),
              read_only=True),
    ParamSpec("baseline", "string", _CFG.baseline,
              "undamaged reference: " + "; ".join(f"'{k}' ({v})" for k, v in
                                                  BASELINE_MODES.items())
              + "; or a path to a baseline JSON file", read_only=True),
    ParamSpec("learn_revs", "integer", _CFG.learn_revs,
              "revolutions averaged into a learned baseline", range=(2, 100000), read_only=True),
    ParamSpec("baseline_save_path", "string", _CFG.baseline_save_path,
              "write the learned baseline to this JSON file ('' = no)", read_only=True),
    ParamSpec("advance_ratio", "double", _CFG.advance_ratio,
              "flight condition (advance ratio mu) until /rotor/flight_condition arrives; "
              "the feature map for it is built first", range=ADVANCE_RATIO_RANGE,
              read_only=True),
    ParamSpec("thrust_coefficient_over_solidity", "double",
              _CFG.thrust_coefficient_over_solidity,
              "flight condition (C_T/sigma) until /rotor/flight_condition arrives",
              range=CT_SIGMA_RANGE, read_only=True),
    ParamSpec("detection_threshold", "double", _ISO.detection_threshold,
              "a harmonic change counts when above this fraction of its Table 2 negligible "
              "bound (and detection_sigma times its noise)", range=(0.0, 10.0),
              runtime=_CHANGES),
    ParamSpec("detection_sigma", "double", _ISO.detection_sigma,
              "... and above this many standard deviations of noise", range=(0.0, 1000.0),
              runtime=_CHANGES),
    ParamSpec("detection_chi2", "double", _ISO.detection_chi2,
              "or when the best fault explains more than this whitened chi-square of the "
              "change", range=(0.0, 1e9), runtime=_CHANGES),
    ParamSpec("noise_floor", "double", _ISO.noise_floor,
              "noise floor of the whitening, fraction of the Table 2 negligible bound",
              range=(1e-9, 1.0), runtime=_CHANGES),
    ParamSpec("poor_match_threshold", "double", _ISO.poor_match_threshold,
              "fraction of the change the explanation may leave unexplained before the match "
              "is called poor (incomplete)", range=(0.0, 1.0), runtime=_CHANGES),
    ParamSpec("max_faults", "integer", _ISO.max_faults,
              "simultaneous faults (on different blades) the explanation may name",
              range=(1, 3), runtime=_CHANGES),
    ParamSpec("extra_fault_chi2", "double", _ISO.extra_fault_chi2,
              "whitened chi-square a further fault must remove to be named", range=(0.0, 1e9),
              runtime=_CHANGES),
    ParamSpec("extra_fault_fraction", "double", _ISO.extra_fault_fraction,
              "... and the fraction of what the faults before it left unexplained (Table 2 "
              "units) it must explain",
              range=(0.0, 1.0), runtime=_CHANGES),
    ParamSpec("credibility", "double", _ISO.credibility,
              "a kind less probable than this is named with its ambiguity group",
              range=(0.5, 1.0), runtime=_CHANGES),
    ParamSpec("group_member_probability", "double", _ISO.group_member_probability,
              "kinds at least this probable join an ambiguity group", range=(0.0, 0.5),
              runtime=_CHANGES),
    ParamSpec("n_fit", "integer", _FIT.n_fit,
              "harmonics in the least-squares model (>= 8; more guard against leakage of "
              "higher harmonics)", range=(8, 24), read_only=True),
    ParamSpec("min_samples_margin", "integer", _FIT.margin,
              "samples a revolution needs beyond 2 n_fit + 1", range=(0, 1000), read_only=True),
    ParamSpec("max_gap_deg", "double", _FIT.max_gap_deg,
              "largest azimuth gap (deg) a fitted revolution may have", unit="deg",
              range=(1.0, 360.0), read_only=True),
    ParamSpec("feature_map", "string", "auto",
              "'auto' (cache, else build in a child process), 'thread' (build in a thread), "
              "'none', or a path to a map .npz", read_only=True),
    ParamSpec("feature_map_envelope", "bool", True,
              "map the whole envelope grid (mu x C_T/sigma) after the configured condition, "
              "so the isolation follows the flight condition; false: the configured "
              "condition only", read_only=True),
    ParamSpec("feature_map_cache_dir", "string", "",
              "feature map cache ('' = $XDG_CACHE_HOME/sh60_rotor)", read_only=True),
    ParamSpec("publish_rate", "double", 1.0, "/diagnostics rate (Hz of ROS time)", unit="Hz",
              range=(0.01, 100.0), read_only=True),
    ParamSpec("process_rate", "double", 20.0, "rate of the fitting timer (Hz, steady clock)",
              unit="Hz", range=(0.1, 1000.0), read_only=True),
    ParamSpec("stale_timeout", "double", 1.5,
              "seconds without data (wall or ROS time, whichever is first) before the data "
              "status is STALE", unit="s", range=(0.1, 3600.0), read_only=True),
    ParamSpec("clock_timeout", "double", 3.0,
              "with use_sim_time: wall seconds without a /clock message before a warning "
              "(log and data status)", unit="s", range=(0.1, 3600.0), read_only=True),
    ParamSpec("max_sample_loss", "double", _CFG.max_sample_loss,
              "fraction of the reference sample count a revolution may lack and still be used",
              range=(0.0, 0.9), read_only=True),
    ParamSpec("change_sigma", "double", _CFG.change_sigma,
              "change-point test of the averaging window: standard deviations of its "
              "chi-square (0 = off)", range=(0.0, 1000.0), read_only=True),
    ParamSpec("restart_gap", "double", _CFG.restart_gap_s,
              "a gap in the data stamps longer than this (s) restarts the averaging", unit="s",
              range=(0.0, 3600.0), read_only=True),
    ParamSpec("stream_timeout", "double", 0.5,
              "wall seconds after which a silent stream no longer holds back the others (it is "
              "then STALE on the data status and revolutions without it are not judged); a "
              "stream arriving later than this is a WARN",
              unit="s", range=(0.01, 60.0), read_only=True),
    ParamSpec("qos_depth", "integer", DATA_QOS_DEPTH,
              "keep-last depth of the reliable data subscriptions (default: the depth the "
              "sim offers)", range=(1, 1000000), read_only=True),
    ParamSpec("raw_subscriptions", "bool", True,
              "take the serialised messages off the queues on a timer and decode them in "
              "batches with numpy; false: one rclpy message object per sample (slower: the "
              "Python cost per message)", read_only=True),
    ParamSpec("feature_log", "string", "",
              "write per-revolution harmonic features (sh60_rotor/msg/HarmonicFeatures on "
              "/hums/features) and the published verdicts (sh60_rotor/msg/HumsVerdict on "
              "/hums/verdict) to a new MCAP bag at this path, closed on shutdown ('' = off)",
              read_only=True),
]

#: the valid values of ``baseline``, as a refusal reason spells them
BASELINE_CHOICES = (", ".join(f"'{k}'" for k in BASELINE_MODES)
                    + " or the path of a baseline JSON file")

#: ``{name: spec}`` of :data:`HUMS_PARAMETERS`
PARAMETERS = {s.name: s for s in HUMS_PARAMETERS}
#: parameters that may change while running (the isolation settings; the others are read-only)
RUNTIME = tuple(s.name for s in HUMS_PARAMETERS if not s.read_only)


def hums_parameter_defaults() -> dict:
    """``{name: default}`` of every ``hums_node`` parameter."""
    return {s.name: s.default for s in HUMS_PARAMETERS}


def validate_hums_parameters(params: Mapping[str, Any], strict: bool = True) -> dict:
    """Every ``hums_node`` parameter, checked, from a (partial) parameter dict.

    Parameters
    ----------
    params : mapping
        Parameter name -> value (missing names take their defaults).
    strict : bool
        Names outside the schema are an error (rclpy's own ``use_sim_time`` and
        ``start_type_description_service`` are accepted).

    Returns
    -------
    dict
        Name -> checked value (floats for doubles), every parameter of the schema.

    Raises
    ------
    ValueError
        With a reason naming the offending parameter and its valid values: a wrong type, a
        non-finite or out-of-range number, an empty ``baseline``, ``baseline`` ``'model'``
        without a feature map.
    """
    if strict:
        unknown = sorted(set(params) - set(PARAMETERS) - RCLPY_BUILTIN_PARAMETERS)
        if unknown:
            raise ValueError("unknown parameter(s) " + ", ".join(unknown) + " of hums_node; "
                             "valid: " + ", ".join(PARAMETERS))
    p = schema_values(HUMS_PARAMETERS, params)
    if not p["baseline"]:
        raise ValueError(f"baseline must be {BASELINE_CHOICES}")
    if p["baseline"] == "model" and p["feature_map"] == "none":
        raise ValueError("baseline 'model' needs the feature map (feature_map != 'none')")
    return p


def hums_config(p: Mapping[str, Any], node_name: str | None = None) -> HumsConfig:
    """The monitor's configuration from checked parameters (:func:`validate_hums_parameters`).

    Parameters
    ----------
    p : mapping
        Every ``hums_node`` parameter.
    node_name : str, optional
        Node name in the status names (default :data:`rotor_sim.wire.HUMS_NODE`).

    Returns
    -------
    HumsConfig
    """
    cfg = HumsConfig(
        average_revs=p["average_revs"], baseline=p["baseline"], learn_revs=p["learn_revs"],
        advance_ratio=p["advance_ratio"],
        thrust_coefficient_over_solidity=p["thrust_coefficient_over_solidity"],
        baseline_save_path=p["baseline_save_path"],
        fit=FitSettings(n_fit=p["n_fit"], margin=p["min_samples_margin"],
                        max_gap_deg=p["max_gap_deg"]),
        isolation=IsolationSettings(
            p["detection_threshold"], p["detection_sigma"], p["detection_chi2"],
            p["noise_floor"], p["poor_match_threshold"], max_faults=p["max_faults"],
            extra_fault_chi2=p["extra_fault_chi2"],
            extra_fault_fraction=p["extra_fault_fraction"], credibility=p["credibility"],
            group_member_probability=p["group_member_probability"]),
        max_sample_loss=p["max_sample_loss"], change_sigma=p["change_sigma"],
        restart_gap_s=p["restart_gap"])
    if node_name is not None:
        cfg.node_name = node_name
    return cfg


def markdown_hums_parameter_table() -> str:
    """The node's parameter table (Markdown)."""
    return markdown_table(HUMS_PARAMETERS)
