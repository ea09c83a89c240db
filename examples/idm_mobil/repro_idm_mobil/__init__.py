"""IDM + MOBIL driving the CAVs: a baseline that needs no learning, as a plugin of ``repro``.

Every policy step each CAV reads the current traffic state (positions, speeds, lanes; nothing of the
future) and picks one of the env's meta-actions with the simulator's own rules, the ones its HDVs drive
by (:mod:`repro.sim.dynamics`):

- a lane change where MOBIL accepts the lane it leads to (``mobil_accepts``: safe for the new follower and
  worth it, politeness included), so a ramp CAV merges as an HDV would;
- otherwise FASTER / SLOWER / IDLE from IDM's acceleration behind its leader (``idm_acceleration`` with the
  top speed level as the desired speed; the obstacle closing the ramp is a leader too) against a threshold.

Only actions the env's mask allows are taken.  Installed (``pip install -e examples/idm_mobil``), it is the
algorithm ``idm-mobil`` of every ``repro`` command through the ``repro.algorithms`` entry point below;
nothing in ``repro/`` names it.
"""

from repro.algorithms import Algorithm

ALGORITHM = Algorithm(
    "idm-mobil", "IDM + MOBIL", config="repro_idm_mobil.config:IDMMOBILConfig",
    train="repro_idm_mobil.controller:train", test="repro_idm_mobil.controller:play",
    # "training" plays its episodes with the fixed controller (a flat curve beside the learners'); nothing is
    # random in it: one run per cell
    learns=True, deterministic=True)
