"""`import tram` registers every gymnasium id, cheaply: in a fresh interpreter each of the three
usual forms makes every env, and neither torch nor any simulator module is imported."""

import json
import subprocess
import sys

import pytest

from tram.sim.registration import env_ids

IDS = [e.id for e in env_ids()]

CHECK = """
import json, sys
import gymnasium as gym
made = {}
for env_id in %r:
    env = gym.make(PREFIX + env_id)
    obs, _ = env.reset(seed=0)
    made[env_id] = [type(env.unwrapped).__module__, list(obs.shape)]
print(json.dumps(made))
"""

FORMS = {
    "import tram": "import tram\nPREFIX = ''",
    "gym.register_envs(tram)": "import gymnasium as gym, tram\ngym.register_envs(tram)\nPREFIX = ''",
    "module:id": "PREFIX = 'tram:'",  # gymnasium imports tram itself
}


def fresh(code: str) -> str:
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert r.returncode == 0, r.stderr
    return r.stdout


@pytest.mark.parametrize("form", FORMS)
def test_every_id_makes_in_a_fresh_interpreter(form):
    made = json.loads(fresh(FORMS[form] + CHECK % (IDS,)).splitlines()[-1])
    assert set(made) == set(IDS)
    for env_id, (module, shape) in made.items():
        assert module.startswith("tram.sim") and shape, env_id


def test_import_tram_registers_without_torch_or_simulators():
    out = fresh(
        "import sys, json, tram, gymnasium as gym\n"
        "print(json.dumps([sorted(m for m in sys.modules if m.startswith(('tram', 'torch'))),"
        " sorted(k for k in gym.registry if k.startswith('tram/'))]))"
    )
    modules, registered = json.loads(out)
    assert "torch" not in modules
    # the registration table and the plug-ins' declarations, no simulator, agent or report
    assert {m.split(".")[1] for m in modules if "." in m} <= {
        "sim",
        "contract",
        "plugins",
        "errors",
    }
    assert not [
        m for m in modules if m.startswith(("tram.sim.paper", "tram.agents", "tram.report"))
    ]
    assert registered == sorted(IDS)


def test_register_is_idempotent_and_keeps_kwargs():
    import gymnasium as gym

    from tram.plugins.paper_d import OVERTAKE_ID
    from tram.sim.registration import register

    register()
    register()
    assert gym.spec(OVERTAKE_ID).kwargs == {"params": {"overtake": True}}
    assert all(gym.spec(i).vector_entry_point for i in IDS)
