"""The two ways to write a rule base: the paper's printed 3x9 table and an explicit rule list.

Table form (``[rules.table]``), exactly as the paper prints it: one row per e_theta term; each
row holds one block per e_y term (in declared order, separated by ``|``), each block one cell per
de_theta term (declared order). A cell is an output term name or ``-`` for "no rule"::

    [rules.table]
    #    e_y = N  | e_y = Z | e_y = P     (columns inside a block: de_theta = N Z P)
    N = "P N N    | P N N   | P N N"
    Z = "N N P    | N - P   | N P P"
    P = "N P P    | N P P   | N P P"

List form (``[[rules.list]]``), what a MATLAB .fis can express: any subset of inputs, negation,
a weight and AND/OR::

    [[rules.list]]
    if = { e_theta = "P", e_y = "not Z" }
    then = "N"
    weight = 1.0        # optional, 0 < weight <= 1
    connective = "and"  # optional, "and" | "or"
"""

from __future__ import annotations

from typing import Any

from .model import INPUT_NAMES, Antecedent, Rule, Variable

NO_RULE = "-"


def parse_rule_table(r, data: dict, inputs: tuple[Variable, ...], output: Variable) -> list[Rule]:
    """Rules from the table form; the caller's reader ``r`` builds located errors."""
    rows_var, blocks_var, cols_var = inputs
    row_names = [t.name for t in rows_var.terms]
    for key in data:
        if key not in row_names:
            raise r.fail(f"rules.table.{key}", f"a row per e_theta term ({', '.join(row_names)})", key)
    rules = []
    for row_index, row_name in enumerate(row_names):
        key = f"rules.table.{row_name}"
        if row_name not in data:
            raise r.fail(key, "a row for every e_theta term", "nothing (row missing)")
        cells = _row_cells(r, key, data[row_name], len(blocks_var.terms), len(cols_var.terms))
        for cell_index, cell in enumerate(cells):
            if cell == NO_RULE:
                continue
            if cell not in [t.name for t in output.terms]:
                raise r.fail(
                    f"{key} (cell {cell_index + 1})",
                    f"an output term ({', '.join(t.name for t in output.terms)}) or '-'",
                    cell,
                )
            block, column = divmod(cell_index, len(cols_var.terms))
            antecedents = (Antecedent(0, row_index), Antecedent(1, block), Antecedent(2, column))
            rules.append(Rule(antecedents=antecedents, consequent=output.term_index(cell)))
    return rules


def _row_cells(r, key: str, text: Any, n_blocks: int, n_cols: int) -> list[str]:
    """Split one table row into its cells, checking the block structure when '|' is used."""
    if not isinstance(text, str):
        raise r.fail(key, "a string of cells such as \"P N N | P N N | P N N\"", text)
    shape = f"{n_blocks} blocks (e_y terms) of {n_cols} cells (de_theta terms)"
    if "|" in text:
        blocks = [b.split() for b in text.split("|")]
        if len(blocks) != n_blocks or any(len(b) != n_cols for b in blocks):
            raise r.fail(key, shape, text)
        return [cell for block in blocks for cell in block]
    cells = text.split()
    if len(cells) != n_blocks * n_cols:
        raise r.fail(key, shape, text)
    return cells


def parse_rule_list(r, data: Any, inputs: tuple[Variable, ...], output: Variable) -> list[Rule]:
    """Rules from ``[[rules.list]]`` entries."""
    if not isinstance(data, list):
        raise r.fail("rules.list", "an array of tables ([[rules.list]])", data)
    return [_list_rule(r, entry, f"rules.list[{i}]", inputs, output) for i, entry in enumerate(data)]


def _list_rule(r, entry: Any, path: str, inputs: tuple[Variable, ...], output: Variable) -> Rule:
    if not isinstance(entry, dict):
        raise r.fail(path, "a table with if/then", entry)
    r.only_keys(entry, ("if", "then", "weight", "connective"), f"{path}.")
    condition = r.table(entry, "if", f"{path}.")
    if not condition:
        raise r.fail(f"{path}.if", "at least one input = term", "an empty table")
    antecedents = []
    for name, text in condition.items():
        key = f"{path}.if.{name}"
        if name not in INPUT_NAMES:
            raise r.fail(key, f"an input ({', '.join(INPUT_NAMES)})", name)
        var = inputs[INPUT_NAMES.index(name)]
        negated, term = _term_ref(r, key, text)
        if term not in [t.name for t in var.terms]:
            raise r.fail(key, f"a term of {name} ({', '.join(t.name for t in var.terms)})", term)
        antecedents.append(Antecedent(INPUT_NAMES.index(name), var.term_index(term), negated))
    then = r.string(entry, "then", f"{path}.")
    if then not in [t.name for t in output.terms]:
        raise r.fail(f"{path}.then", f"an output term ({', '.join(t.name for t in output.terms)})", then)
    weight = r.number(entry, "weight", f"{path}.", 1.0)
    if not 0 < weight <= 1:
        raise r.fail(f"{path}.weight", "0 < weight <= 1", weight)
    connective = r.choice(entry, "connective", f"{path}.", ("and", "or"), "and")
    return Rule(
        antecedents=tuple(sorted(antecedents, key=lambda a: a.input)),
        consequent=output.term_index(then),
        weight=weight,
        connective=connective,
    )


def _term_ref(r, key: str, text: Any) -> tuple[bool, str]:
    """``"N"`` -> (False, "N"); ``"not N"`` -> (True, "N")."""
    if not isinstance(text, str):
        raise r.fail(key, 'a term name such as "N" or "not N"', text)
    words = text.split()
    if len(words) == 2 and words[0] == "not":
        return True, words[1]
    if len(words) == 1:
        return False, words[0]
    raise r.fail(key, 'a term name such as "N" or "not N"', text)
