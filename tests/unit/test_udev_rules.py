"""The shipped udev rules: syntax, and the names the driver nodes default to."""
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[2]
RULES = ROOT / "udev" / "99-dhc-serial.rules"
# udev(7): match keys take == / !=, assignment keys = += -= :=
_MATCH = {"ACTION", "SUBSYSTEM", "SUBSYSTEMS", "DRIVER", "DRIVERS", "KERNEL", "KERNELS"}
_ASSIGN = {"SYMLINK", "GROUP", "MODE", "OWNER", "RUN"}
_PAIR = re.compile(r'^\s*([A-Z]+)(?:\{([A-Za-z_]+)\})?\s*(==|!=|\+=|-=|:=|=)\s*"([^"]*)"\s*$')


def _rules():
    rules = []
    for line in RULES.read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        pairs = []
        for part in line.split(","):
            m = _PAIR.match(part)
            assert m, f"not a udev key/value: {part!r} in {line!r}"
            pairs.append(m.groups())
        rules.append(pairs)
    return rules


def test_rules_parse_with_valid_keys_and_operators():
    rules = _rules()
    assert len(rules) == 3
    for pairs in rules:
        for key, attr, op, _ in pairs:
            if key in ("ATTR", "ATTRS"):
                assert attr, key
                assert op in (("==", "!=") if key == "ATTRS" else ("==", "!=", "="))
            elif key in _MATCH:
                assert op in ("==", "!="), (key, op)
            else:
                assert key in _ASSIGN and op in ("=", "+=", "-=", ":="), (key, op)


def test_links_match_the_node_defaults_and_latency_is_set():
    def default_port(package, module):
        path = ROOT / "ros2_ws" / "src" / package / package / f"{module}.py"
        text = path.read_text()
        return re.search(r'"port": \("([^"]+)"', text).group(1)

    links = {}
    for pairs in _rules():
        d = {(k, a): v for k, a, _, v in pairs}
        if ("SYMLINK", None) in d:
            links[d[("SYMLINK", None)]] = d
            assert d[("GROUP", None)] == "dialout" and d[("MODE", None)] == "0660"
        else:
            assert d[("ATTR", "latency_timer")] == "1" and d[("DRIVER", None)] == "ftdi_sio"
    assert links["dhc_servo"][("ATTRS", "idProduct")] == "6014"   # U2D2: FT232H
    assert links["dhc_create"][("ATTRS", "idProduct")] == "6015"  # Create 2 cable: FT231X
    assert default_port("dhc_create_driver", "create_driver_node") == "/dev/dhc_create"
    assert default_port("dhc_servo_driver", "servo_driver_node") == "/dev/dhc_servo"


def test_deployment_doc_installs_the_file():
    doc = (ROOT / "docs" / "deployment.md").read_text()
    assert "sudo install -m 0644 udev/99-dhc-serial.rules /etc/udev/rules.d/" in doc
    assert "udevadm control --reload-rules" in doc
