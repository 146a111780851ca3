"""Fine positioning by breakaway pulses: the last stage of the stick-slip compensation.

Why: with static friction above Coulomb friction every breakaway ends in a slip whose length a
smooth command cannot control, because the chamber pressures follow the command only with a
lag. A short pulse of the command beyond the breakaway level, followed at once by a
counter-command (a brake), cuts the time the force stays above the sliding friction, so the
slip becomes short and grows about linearly with the pulse's height (impulsive control of
stick-slip: Yang & Tomizuka, ASME JDSMC 1988; pneumatic precision positioning: Zhu & Barth,
IJFP 2010).

Once the piston rests within ``capture`` of the setpoint the stage takes over from the
controller and cycles: settle at neutral until at rest (observe the last pulse, adapt the
map); preload inside the band; pulse at the band's edge plus an excess chosen from a jump map
learnt online; brake for one sample. It only returns target commands: the caller passes them
through :meth:`mpc.Constraints.clip_move`. docs/pulse.md describes every rule and where each
number comes from.

Modules: :mod:`.settings` (:class:`PulsePositioner`), :mod:`.jump_map` (:class:`JumpMap`),
:mod:`.policies` (:class:`FreePolicy`), :mod:`.slew_limited` (:class:`SlewLimitedPolicy`), :mod:`.state`
(:class:`PulseState`), :mod:`.records` (the named records) and :mod:`.constants`.
"""

from .constants import LOCAL_MM, MEMORY, PRECISION_MEMORY, PRELOAD_MAX, RESOLVED, SLEW_JUMP0, SLEW_SLOPE0
from .jump_map import JumpMap
from .policies import FreePolicy
from .slew_limited import SlewLimitedPolicy
from .records import Breakaway, InFlight, LocalView, Observation
from .settings import PulsePositioner
from .state import Phase, PulseState, Stop

__all__ = ["PulsePositioner", "PulseState", "JumpMap", "FreePolicy", "SlewLimitedPolicy", "Observation",
           "Breakaway", "LocalView", "InFlight", "Phase", "Stop", "SLEW_JUMP0", "SLEW_SLOPE0", "PRELOAD_MAX",
           "LOCAL_MM", "MEMORY", "PRECISION_MEMORY", "RESOLVED"]
