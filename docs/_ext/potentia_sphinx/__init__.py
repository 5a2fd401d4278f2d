"""Sphinx directives that generate pages of potentia's site from the code, so that they cannot drift from it.

``.. potentia-scene-keys::``
    every table and key of the scene format, from :mod:`potentia.scenes.schema` (:mod:`.scene_keys`);
``.. potentia-cli::``
    every command of ``potentia``, from the argparse parser ``potentia.cli.build_parser`` builds (:mod:`.cli`);
``.. potentia-benchmarks::``
    the benchmark tables, from ``benchmarks/results.json`` (:mod:`.benchmarks`).

Each module writes reStructuredText (a list of lines) from its source; the directives parse it in place.
"""

from __future__ import annotations

from collections.abc import Callable

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles


class GeneratedDirective(SphinxDirective):
    """A directive whose content is reStructuredText made by :attr:`generate`, parsed where it stands.

    ``generate(names, underline)`` writes the parts named in the directive's arguments (every part, each
    under a title underlined with ``underline``, when there are none) and raises ValueError for a name it
    does not know, which the build reports as an error of the directive.
    """

    optional_arguments = 20
    option_spec = {"underline": directives.unchanged}
    generate: Callable[[list[str] | None, str], list[str]]

    def lines(self) -> list[str]:
        try:
            return type(self).generate(self.arguments or None, self.options.get("underline", "~"))
        except ValueError as exc:
            raise self.error(str(exc)) from None

    def depends_on(self) -> list[str]:
        """Files that the generated text is made from (a change rebuilds the page)."""
        return []

    def run(self) -> list[nodes.Node]:
        for path in self.depends_on():
            self.env.note_dependency(path)
        node = nodes.section()
        node.document = self.state.document
        source = self.get_source_info()[0]
        nested_parse_with_titles(self.state, StringList(self.lines(), source=source), node)
        return node.children


def setup(app):
    from . import benchmarks, cli, scene_keys

    app.add_directive("potentia-scene-keys", scene_keys.SceneKeysDirective)
    app.add_directive("potentia-cli", cli.CliDirective)
    app.add_directive("potentia-benchmarks", benchmarks.BenchmarksDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
