"""The trial simulator: a person on a moving platform, recorded as a lab records a trial.

* :mod:`.dynamics` — the person: a nonlinear inverted pendulum with a delayed ankle controller
  that steps when it cannot recover;
* :mod:`.trial` — one trial as motion capture records it (:func:`simulate_trial`), sessions;
* :mod:`.bag` — trials as rosbag2 MCAP bags and back, the shipped sample bags;
* :mod:`.cli` — the ``simulate`` command; :mod:`.defaults` — the person, lab and recording.

docs/simulator.md describes the model, what the bags hold, and why the small perturbations
give only modest negative Hof margins.
"""

from .bag import read_trial_bag, sample_bag_trials, TrialBag, write_sample_bags, write_trial_bag
from .cli import main
from .defaults import (
    ARRIVAL_JITTER_S, BOS_BACKWARD, BOS_FORWARD, BOS_LEFT, BOS_RIGHT, COM_NOISE_M, default_bounds,
    DEFAULT_HEIGHT, DEFAULT_LEAD_S, DEFAULT_MASS, default_profiles_path, DEFAULT_RATE_HZ,
    default_subject, DEFAULT_TAIL_S, EVENT_LOG_DELAY_S, LAB_AXIS, LAB_PLATFORM_ORIGIN,
    PLATFORM_POS_NOISE_M, PLATFORM_VEL_NOISE_MPS, SAMPLE_BAGS, SIM_DT, TOPICS, TORQUE_MODELS,
    TRIGGER_STAMP_NS, VELOCITY_CUTOFF_HZ, VELOCITY_FILTERS,
)
from .dynamics import ControllerParams, open_loop_response, SteppingParams
from .trial import perturbed_axes, simulate_session, simulate_trial, SimulatedTrial

__all__ = [
    "ARRIVAL_JITTER_S", "BOS_BACKWARD", "BOS_FORWARD", "BOS_LEFT", "BOS_RIGHT", "COM_NOISE_M",
    "ControllerParams", "DEFAULT_HEIGHT", "DEFAULT_LEAD_S", "DEFAULT_MASS", "DEFAULT_RATE_HZ",
    "DEFAULT_TAIL_S", "EVENT_LOG_DELAY_S", "LAB_AXIS", "LAB_PLATFORM_ORIGIN",
    "PLATFORM_POS_NOISE_M", "PLATFORM_VEL_NOISE_MPS", "SAMPLE_BAGS", "SIM_DT", "SimulatedTrial",
    "SteppingParams", "TOPICS", "TORQUE_MODELS", "TRIGGER_STAMP_NS", "TrialBag",
    "VELOCITY_CUTOFF_HZ", "VELOCITY_FILTERS", "default_bounds", "default_profiles_path",
    "default_subject", "main", "open_loop_response", "perturbed_axes", "read_trial_bag",
    "sample_bag_trials", "simulate_session", "simulate_trial", "write_sample_bags",
    "write_trial_bag",
]
