"""Property-based tests of the scenario reader: whatever a scenario file
holds, ``load_scenario`` gives a checked scenario or one ``ScenarioError``;
an accepted scenario holds only finite numbers."""

import math

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydrake.common.yaml import yaml_dump_typed

from fuzzing import examples
from orion_drake.errors import ScenarioError
from orion_drake.scenario import _UntaggedLoader, load_scenario

WHOLE = yaml_dump_typed(load_scenario("mug_on_coaster"))
"""The task's scenario as one file (its base merged in), Drake's tags kept."""

VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-10**12, 10**12), st.text(max_size=8),
    st.sampled_from([".nan", ".inf", "-.inf", "1e400", "-1", "0", "[]", "{}", "[1, 2]",
                     "package://orion_drake_models/../x.sdf", "file:///etc/hostname"]),
    st.floats(allow_nan=True, allow_infinity=True),
)


def _leaf_lines(text: str) -> list[int]:
    return [i for i, line in enumerate(text.splitlines())
            if ":" in line and not line.rstrip().endswith(":") and not line.lstrip().startswith("#")]


LEAVES = _leaf_lines(WHOLE)


def _mutated(index: int, value, delete: bool) -> str:
    lines = WHOLE.splitlines()
    i = LEAVES[index % len(LEAVES)]
    if delete:
        del lines[i]
    else:
        key = lines[i].split(":", 1)[0]
        text = value if isinstance(value, str) and value[:1] in ".-0[{pf1" else yaml.safe_dump(
            value, default_flow_style=True).strip().removesuffix("...").strip()
        lines[i] = f"{key}: {text}"
    return "\n".join(lines) + "\n"


def _finite_numbers(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite_numbers(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite_numbers(v) for v in value)
    return True


@settings(**examples(60), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(index=st.integers(0, 10**6), value=VALUES, delete=st.booleans())
def test_a_mutated_scenario_loads_checked_or_is_one_scenario_error(tmp_path, index, value, delete):
    path = tmp_path / "s.scenario.yaml"
    path.write_text(_mutated(index, value, delete))
    try:
        scenario = load_scenario(path)
    except ScenarioError as e:
        assert str(path) in str(e) and "\n" not in str(e)
        return
    dumped = yaml.load(yaml_dump_typed(scenario), Loader=_UntaggedLoader)
    assert _finite_numbers(dumped), "an accepted scenario holds only finite numbers"
    assert scenario.plant_config.time_step > 0
