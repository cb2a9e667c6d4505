#!/usr/bin/env python3
"""One vocabulary: the names people type and read against docs/GLOSSARY.md.

Collects the quantity names of
  - lidar-model --help (every option of every command),
  - lidarctl --help (its option table, and the options its command list shows),
  - config/default.toml and config/examples/*.toml (every key),
  - proto/API.md (the keys of its JSON examples, the names of its parameter and result
    descriptions and tables),
and checks that each is a name of the glossary's tables (a configuration key may leave out
the word its section says: [beam] diameter_m is beam_diameter_m), or one of the names below
that are not quantities, or a PENDING name. It also checks that every glossary unit matches
its name's suffix, that no name is listed twice, and that every PENDING name is still in
use (so that the list empties as the renames land).

Usage: check_glossary.py SOURCE_DIR LIDAR_MODEL LIDARCTL
Exit status 0 when everything agrees, 1 with one line per problem otherwise.
Standard library only.
"""

import glob
import json
import os
import re
import subprocess
import sys

# The unit each name suffix stands for, longest suffix first. A name without one of these
# suffixes is dimensionless, a count, or not a number.
SUFFIX_UNITS = [
    ("_w_per_m2_sr_nm", "W/(m2 sr nm)"),
    ("mv_per_photoelectron", "mV"),
    ("_per_hour", "1/h"),
    ("_per_um", "1/um"),
    ("_per_m", "1/m"),
    ("_um_s2", "um/s2"),
    ("_um_s", "um/s"),
    ("_bytes", "bytes"),
    ("_bits", "bits"),
    ("_rad", "rad"),
    ("_deg", "deg"),
    ("_m2", "m2"),
    ("_um", "um"),
    ("_nm", "nm"),
    ("_mm", "mm"),
    ("_ms", "ms"),
    ("_hz", "Hz"),
    ("_mv", "mV"),
    ("_sr", "sr"),
    ("_m", "m"),
    ("_s", "s"),
    ("_j", "J"),
    ("_v", "V"),
]
WHOLE_NAME_UNITS = {"baud": "Bd"}
# Units a name without a suffix may have: dimensionless, a count, a timestamp, or the
# detector's own unit (the fit's background is in counts or mV, whichever the detector).
UNSUFFIXED_UNITS = {"1", "count", "ISO 8601 UTC", "counts or mV"}

# Names that are not quantities: methods and actions, flags and booleans, choices and their
# values, identifiers, paths and addresses, texts. They need no unit and no glossary row.
NOT_QUANTITIES = {
    # command-line plumbing
    "help", "format", "out", "profiles", "method", "details", "socket", "tcp", "token_file",
    "json", "no_wait", "no_record",
    # choices (their values are spelt once, docs/GLOSSARY.md "Conventions")
    "profile", "detector", "kind", "model", "axis", "driver", "approach", "preset", "parity",
    "word_order", "homing_direction", "trigger_active", "inhibit_active", "memory", "level",
    "target", "verdict", "state", "previous", "role", "category",
    # a list whose fields are base_m, top_m, edge_m, extinction_per_m, lidar_ratio_sr
    "aerosol",
    # random seeds and identifiers
    "seed", "id", "operation", "code", "unit_id", "serial_number", "product_ids", "recorder",
    "chip", "trigger_line", "inhibit_line", "consumer", "device", "host", "port", "tcp_port",
    "address_base", "position_address", "status_address", "alarm_code_address",
    "single_write_function", "controller", "version", "api", "commit",
    # flags and booleans
    "record", "enabled", "journald", "tcp_enabled", "analog", "photon_counting", "can_home",
    "can_set_position", "position_input_registers", "ok", "trusted", "moving", "homing",
    "armed", "firing", "inhibited", "acquiring", "alarm", "raised", "null_move", "simulated",
    "persisted", "cancelled", "busy", "available", "inhibit_input", "output_active", "value", "realign",
    # paths, texts and settings that are not numbers
    "unix_socket", "socket_mode", "socket_group", "tcp_address", "operator_token_file",
    "state_dir", "file", "file_error", "persist_error", "storage_error", "untrusted_reason",
    "message", "reason", "step", "what", "error", "fault", "source", "toml", "token", "note",
    "actuator", "name", "polarisation", "dark", "channel", "licel", "dataset", "config",
    "channels", "out_dir", "overwrite", "address", "allowed_origins", "unit",
    "instrument_id", "topic_prefix", "username", "password_file", "tls_ca_file", "tls_cert_file",
    "tls_key_file", "command_token_file", "commands", "publish_profiles",
    # lidarctl fleet: the broker's address, the base topic, the login, a flag
    "mqtt", "prefix", "user", "tls_ca", "watch",
    # objects and arrays that group fields
    "stage", "axes", "laser", "digitizer", "calibration", "calibrations", "monitor", "cusum",
    "thresholds", "events", "subscribed", "sim_truth", "mechanisms", "result", "alignment",
    "rounds", "history", "positions", "values", "measured",
    # focus.align's verdicts
    "at_limit", "no_actuator",
    # API.md prose: the simulators' actions and fault names, error codes, a symbol
    "action", "status", "set_inhibit", "stage_fault", "digitizer_fault", "set_disk_delay",
    "set_disk_full", "stall_loop", "stall", "broken", "repair", "disconnect", "timeouts",
    "corrupt", "none", "not_supported", "soft_limit", "operator", "s0",
    # error categories (std::error_category names)
    "modbus", "usb", "gpio",
}

# PENDING: names still used by code that is being restructured apart from this change
# (daemon/src/instrument.cpp, daemon/src/api_server.cpp, tools/lidarctl/app.cpp and the
# drivers' configuration sections of config/src/config.cpp). Each maps to the glossary
# name it becomes; docs/GLOSSARY.md "Pending renames" says where. When a rename lands,
# remove its entry: this check fails for a PENDING name that is no longer used.
PENDING = {
}


def unit_of_suffix(name):
    if name in WHOLE_NAME_UNITS:
        return WHOLE_NAME_UNITS[name]
    for suffix, unit in SUFFIX_UNITS:
        if suffix.startswith("_"):
            if name.endswith(suffix) and name != suffix[1:]:
                return unit
        elif name == suffix or name.endswith("_" + suffix):
            return unit
    return None


def read_glossary(path):
    """{name: unit} from every table whose header starts with | name | unit |."""
    names = {}
    problems = []
    in_table = False
    for number, line in enumerate(open(path, encoding="utf-8"), 1):
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|"):
            in_table = False
            continue
        if cells[:2] == ["name", "unit"]:
            in_table = True
            continue
        if not in_table or set(cells[0]) <= {"-"}:
            continue
        m = re.fullmatch(r"`([a-z][a-z0-9_]*)`", cells[0])
        if not m or len(cells) != 4:
            problems.append(f"{path}:{number}: not a row `name` | unit | meaning | where used")
            continue
        name, unit = m.group(1), cells[1]
        if name in names:
            problems.append(f"{path}:{number}: {name} is listed twice")
        names[name] = unit
    return names, problems


def check_units(names):
    problems = []
    for name, unit in sorted(names.items()):
        expected = unit_of_suffix(name)
        if expected is not None and unit != expected:
            problems.append(f"glossary: {name}: unit '{unit}', but its suffix says '{expected}'")
        if expected is None and unit not in UNSUFFIXED_UNITS:
            problems.append(
                f"glossary: {name}: unit '{unit}' without a unit suffix in the name "
                f"(allowed without one: {', '.join(sorted(UNSUFFIXED_UNITS))})")
    return problems


def help_text(program):
    run = subprocess.run([program, "--help"], capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise SystemExit(f"{program} --help exited with {run.returncode}: {run.stderr}")
    return run.stdout


def options_in(text):
    return re.findall(r"(?<![\w-])--([a-z0-9][a-z0-9-]*)", text)


def lidar_model_names(program):
    # Every option of every command: the lines of the per-command option tables.
    text = help_text(program)
    return {o.replace("-", "_") for o in re.findall(r"^  --([a-z0-9][a-z0-9-]*)", text, re.M)}


def lidarctl_names(program):
    text = help_text(program)
    head, _, table = text.partition("\nOptions:\n")
    names = {o.replace("-", "_") for o in re.findall(r"^  --([a-z0-9][a-z0-9-]*)", table, re.M)}
    # The command list shows options too; it must agree with the table.
    names |= {o.replace("-", "_") for o in options_in(head.partition("\nCommands:\n")[2])}
    return names


def toml_keys(path):
    """(table path, key) of every key: the files use [a.b], [[a.b]] and key = value lines."""
    keys = []
    table = ""
    for line in open(path, encoding="utf-8"):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        header = re.match(r"^\[\[?\s*([A-Za-z0-9_.-]+)\s*\]\]?", text)
        if header:
            table = header.group(1)
            continue
        key = re.match(r"^([A-Za-z0-9_-]+)\s*=", text)
        if key:
            keys.append((table, key.group(1)))
    return keys


def config_names(source):
    found = {}
    files = [os.path.join(source, "config", "default.toml")]
    files += sorted(glob.glob(os.path.join(source, "config", "examples", "*.toml")))
    for path in files:
        for table, key in toml_keys(path):
            found.setdefault((table, key), os.path.relpath(path, source))
    return found


def api_names(path):
    text = open(path, encoding="utf-8").read()
    names = set()

    def walk(value):
        if isinstance(value, dict):
            for k, v in value.items():
                names.add(k)
                walk(v)
        elif isinstance(value, list):
            for v in value:
                walk(v)

    # The JSON examples: a block is one document, or one message per line.
    for block in re.findall(r"```json\n(.*?)```", text, re.S):
        try:
            documents = [json.loads(block)]
        except json.JSONDecodeError:
            documents = [json.loads(line) for line in block.splitlines() if line.strip()]
        for d in documents:
            if "jsonrpc" not in d:
                walk(d)
                continue
            for part in ("params", "result", "error"):
                if part in d:
                    walk(d[part])

    # The descriptions and tables from the error table on: `name` spans, and the names of
    # `{"a","b"}` / `{"a": ...}` spans.
    body = text[text.index("\n## Errors"):]
    body = re.sub(r"```.*?```", "", body, flags=re.S)
    for span in re.findall(r"`([^`\n]+)`", body):
        if re.fullmatch(r"[a-z][a-z0-9_]*", span):
            names.add(span)
        elif span.lstrip().startswith("{"):
            names.update(re.findall(r'"([a-z][a-z0-9_]*)"\s*[,}:]', span))
    return names - {"null", "true", "false"}


def main(argv):
    if len(argv) != 4:
        print(__doc__.strip().splitlines()[-3], file=sys.stderr)
        return 2
    source, lidar_model, lidarctl = argv[1:]
    glossary_path = os.path.join(source, "docs", "GLOSSARY.md")
    glossary, problems = read_glossary(glossary_path)
    problems += check_units(glossary)
    for old, new in PENDING.items():
        if new not in glossary:
            problems.append(f"PENDING {old} -> {new}: {new} is not in the glossary")

    used_pending = set()

    def check(name, where, candidates=None):
        candidates = candidates or [name]
        if any(c in glossary or c in NOT_QUANTITIES for c in candidates):
            return
        if name in PENDING:
            used_pending.add(name)
            return
        problems.append(f"{where}: {name} is not in docs/GLOSSARY.md")

    for name in sorted(lidar_model_names(lidar_model)):
        check(name, "lidar-model --" + name.replace("_", "-"))
    for name in sorted(lidarctl_names(lidarctl)):
        check(name, "lidarctl --" + name.replace("_", "-"))
    for (table, key), path in sorted(config_names(source).items()):
        section = [p for p in table.split(".") if not p.isdigit()]
        candidates = [key] + ([section[-1] + "_" + key] if section else [])
        check(key, f"{path}: {table}.{key}" if table else f"{path}: {key}", candidates)
    for name in sorted(api_names(os.path.join(source, "proto", "API.md"))):
        check(name, "proto/API.md")

    for name in sorted(set(PENDING) - used_pending):
        problems.append(f"PENDING {name}: no longer used; remove it from PENDING")

    for p in problems:
        print(p)
    counts = (f"{len(glossary)} glossary names, {len(used_pending)} pending renames in use")
    print(("FAIL: " if problems else "ok: ") + counts)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
