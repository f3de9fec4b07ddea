"""The shared statistics package: what a run's fields and particles say, averaged.

Begun with the fluid profiles averaged over the homogeneous plane and over
time (issue 12); the bed, particle, force and entrainment statistics follow
(issue 13). Modules:

- :mod:`workflow.case_fields` (beside the run record, which reads a case through it): a case's cell
  fields at its written times (reconstructed or decomposed, ASCII or binary) and its cell centres and
  volumes;
- :mod:`.profiles`: the plane- and time-averaged, fluid-weighted profiles;
- :mod:`.wall_units`: u_tau estimates (wall shear, total stress, the drive's) and wall units;
- :mod:`.bed`: the rough-wall log-law fit of the bed level y_b and roughness k_s;
- :mod:`.quadrants`: the quadrant split of the Reynolds shear stress, with a hole size;
- :mod:`.reference`: the comparison with Moser, Kim & Mansour (1999);
- :mod:`.plots`: the profile figure;
- :mod:`.running_means`: the profiles of OpenFOAM's running means (``UMean``, ``UPrime2Mean``);
- :mod:`.run_profiles`: a run directory's profiles, the time windows, ``stats/profiles.csv``;
- :mod:`.run_statistics`: every statistic of a run over a window (stats.json's scalars, stats.h5's
  sections), and one scalar by name for the sweeps;
- :mod:`.stats_files`, :mod:`.figures`, :mod:`.progress`: ``RUN/stats/`` (``entrain stats``), its
  figures, the progress bar;
- :mod:`.run_shields`: the Shields number the scene sets and the run recovers, Phi's bed-load band
  (the formulas: ``workflow/shields.py``);
- :mod:`.report`: ``stats/report.md`` against a study's numbers (``entrain report``), its verdicts
  those of :mod:`.report_gates`.

The particle phase (``docs/statistics-particles.md``), each module with one run-level
function taking the particle history and a :class:`ParticleScene`:

- :mod:`.particle_history`: ``particles.h5`` with its probe velocities, the rows of a window
  and the time each stands for; :mod:`.particle_scene`: the scene's numbers;
- :mod:`.slots`: concentration, particle velocity and flux density in slots (``slot_statistics``);
- :mod:`.transport`: q_s and Phi from the profile and from the particles (``transport_statistics``);
- :mod:`.forces`: drag and lift over the submerged weight against height, the lift band's PDF and
  P(F_L > G) (``force_statistics``);
- :mod:`.entrainment`: events, clusters, the probe's quadrant before them (``entrainment_statistics``);
- :mod:`.viscous_bedload`: laminar bed load, the clear-fluid height, the Shields number (6 Re_b / Ga²)(D / h_f)²,
  the flow rates and the flux in time (``viscous_bedload_statistics``).

:mod:`.choices` holds what a user picks for a run's statistics (``entrain stats``' options: the
force set, the entrainment criteria, the bed fit's lower end), checked in one place.
"""

from .bed import BedFit, BedStatistics, fit_bed, fit_log_law, log_law, log_law_bulk_velocity
from ..case_fields import CaseFields, CellGeometry, cell_geometry, written_times
from .plots import plot_profiles
from .profiles import AXES, FluidProfiles, ProfileAccumulator, height_layers, plane_time_average
from .quadrants import (
    QUADRANTS,
    QuadrantAccumulator,
    QuadrantProfiles,
    QuadrantReference,
    channel_quadrant_reference,
    quadrant_profiles,
)
from .reference import BULK_VELOCITY_PLUS, ChannelReference, channel_reference, compare_with_reference
from .running_means import (
    RunningMeanProfiles,
    fluid_moments,
    profiles_of_running_means,
    running_fluid_profiles,
    running_mean_profiles,
)
from .run_profiles import TimeWindow, parse_window, phase_window, run_fluid_profiles, select_times, write_profiles_csv
from .choices import StatisticsChoices
from .run_statistics import RunStatistics, StatsSection, compute_statistics, scalar_value, statistics_scalar
from .stats_files import write_run_statistics
from .wall_units import (
    FrictionVelocity,
    StressFrictionVelocity,
    WallProfiles,
    drive_friction_velocity,
    friction_velocity,
    in_wall_units,
    stress_friction_velocity,
)
from .entrainment import EntrainmentEvents, EntrainmentStatistics, entrainment_statistics
from .forces import (
    FORCE_SPHERE_SETS,
    ForceProfiles,
    ForceStatistics,
    LiftBand,
    force_sphere_set,
    force_statistics,
)
from .particle_history import HistoryWindow, history_window, read_particle_history
from .particle_scene import ParticleScene
from .slots import SlotProfiles, slot_statistics
from .transport import SedimentTransport, transport_statistics
from .viscous_bedload import ViscousBedload, viscous_bedload_statistics

__all__ = [
    "AXES",
    "BULK_VELOCITY_PLUS",
    "FORCE_SPHERE_SETS",
    "BedFit",
    "BedStatistics",
    "CaseFields",
    "CellGeometry",
    "ChannelReference",
    "EntrainmentEvents",
    "EntrainmentStatistics",
    "FluidProfiles",
    "ForceProfiles",
    "ForceStatistics",
    "FrictionVelocity",
    "HistoryWindow",
    "LiftBand",
    "ParticleScene",
    "ProfileAccumulator",
    "QUADRANTS",
    "QuadrantAccumulator",
    "QuadrantProfiles",
    "QuadrantReference",
    "RunStatistics",
    "RunningMeanProfiles",
    "SedimentTransport",
    "SlotProfiles",
    "StatsSection",
    "StressFrictionVelocity",
    "TimeWindow",
    "ViscousBedload",
    "WallProfiles",
    "cell_geometry",
    "channel_quadrant_reference",
    "channel_reference",
    "compare_with_reference",
    "StatisticsChoices",
    "compute_statistics",
    "drive_friction_velocity",
    "entrainment_statistics",
    "fit_bed",
    "fit_log_law",
    "force_sphere_set",
    "force_statistics",
    "friction_velocity",
    "height_layers",
    "history_window",
    "in_wall_units",
    "log_law",
    "log_law_bulk_velocity",
    "parse_window",
    "phase_window",
    "plane_time_average",
    "plot_profiles",
    "fluid_moments",
    "profiles_of_running_means",
    "quadrant_profiles",
    "read_particle_history",
    "run_fluid_profiles",
    "running_fluid_profiles",
    "running_mean_profiles",
    "scalar_value",
    "select_times",
    "slot_statistics",
    "statistics_scalar",
    "stress_friction_velocity",
    "transport_statistics",
    "viscous_bedload_statistics",
    "write_profiles_csv",
    "write_run_statistics",
    "written_times",
]
