"""The CLI finds the reconstruction package's commands through entry points, like methods."""

from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points

import tactbench.cli as cli


def test_reconstruct_registers_its_commands_as_a_plugin():
    eps = {ep.name: ep.value for ep in entry_points(group=cli.COMMANDS_GROUP)}
    assert eps == {"reconstruct": "reconstruct.cli:add_commands"}
    source = open(cli.__file__).read()
    assert "import reconstruct" not in source and "from reconstruct" not in source
    actions = cli.build_parser()._subparsers._group_actions[0].choices
    assert {"prior", "baseline", "eval", "generate"} <= set(actions)


def test_a_broken_command_plugin_is_named_and_left_out(monkeypatch, capsys):
    broken = EntryPoint("broken", "no_such_package.cli:add_commands", cli.COMMANDS_GROUP)
    real = list(entry_points(group=cli.COMMANDS_GROUP))
    monkeypatch.setattr("importlib.metadata.entry_points",
                        lambda group=None: [*real, broken] if group == cli.COMMANDS_GROUP else [])
    parser = cli.build_parser()
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "'broken'" in err and "reinstall" in err
    assert "prior" in parser._subparsers._group_actions[0].choices  # the others still load
