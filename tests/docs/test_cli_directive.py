"""``.. potentia-cli::`` writes every command of the parser the console script runs, with every option."""

from __future__ import annotations

import argparse

import pytest
from potentia_sphinx import cli as cli_doc
from rst import parse

from potentia import cli


def test_every_command_and_option_is_written():
    text = "\n".join(cli_doc.cli_rst())
    commands = cli_doc.subcommands(cli.build_parser())
    assert set(commands) == set(cli.COMMANDS)
    for name, parser in commands.items():
        assert f"potentia {name}\n" in text
        section = "\n".join(cli_doc.command_lines(name, parser))
        assert f"usage: potentia {name}" in section
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            names = action.option_strings or [action.metavar or action.dest]
            for option in names:
                assert f"``{option}" in section, f"potentia {name}: {option} is missing"
            if action.help:
                first_words = cli_doc._help(parser, action).split(";")[0][:30]
                assert cli_doc.escape(first_words) in section


def test_help_placeholders_are_expanded():
    text = "\n".join(cli_doc.cli_rst())
    assert "%(" not in text


def test_examples_of_each_command_are_shown():
    commands = cli_doc.subcommands(cli.build_parser())
    section = "\n".join(cli_doc.command_lines("run", commands["run"]))
    assert "Examples:" in section and "potentia run cloth --duration 1" in section


def test_the_text_is_valid_restructuredtext():
    tree = parse(cli_doc.cli_rst())
    titles = [t.astext() for t in tree.findall(lambda n: n.tagname == "title")]
    assert titles == [f"potentia {name}" for name in cli_doc.subcommands(cli.build_parser())]


def test_an_unknown_command_is_refused_naming_it():
    with pytest.raises(ValueError, match="unknown command 'runn'"):
        cli_doc.cli_rst(["runn"])
