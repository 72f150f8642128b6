"""Every node parameter is declared with a default and documented in config/<node>.yaml and the
package README, exactly as the code declares it (scripts/gen_node_docs.py regenerates them)."""
import importlib.util
import pathlib

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("gen_node_docs", ROOT / "scripts" / "gen_node_docs.py")
gen = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gen)


@pytest.mark.parametrize("package,node", gen.NODES)
def test_config_and_readme_match_the_declared_parameters(package, node):
    params = gen.load(package, node)
    assert params, f"{node} declares no parameters"
    for name, entry in params.items():
        default, description, options = gen._entry(entry)
        assert description.strip(), f"{node}.{name} has no description"
        assert set(options) <= {"range", "dynamic"}, f"{node}.{name}: unknown options {options}"
        if "range" in options:
            low, high = options["range"]
            assert type(low) is type(high) is type(default), f"{node}.{name}: range and default types differ"
            assert low <= default <= high, f"{node}.{name}: default {default} outside {options['range']}"
        elif isinstance(default, (int, float)) and not isinstance(default, bool):
            pytest.fail(f"{node}.{name}: numeric parameter without a range")
    config_path = gen.SRC / package / "config" / f"{node}.yaml"
    assert yaml.safe_load(config_path.read_text()) == {
        f"/**/{node}": {"ros__parameters": {k: e[0] for k, e in params.items()}}}
    config, readme = gen.expected(package, node)
    assert config_path.read_text() == config, "run scripts/gen_node_docs.py"
    assert (gen.SRC / package / "README.md").read_text() == readme, "run scripts/gen_node_docs.py"
