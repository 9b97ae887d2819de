"""Straight-line C for the Rosenbrock methods' linear algebra on one model's Jacobian pattern.

The embedded solvers factor W = I - hd J on J's active block (the columns that may be non-zero) by
LU, and solve with it six times a RODAS4 step. Where the diagonal pivots are kept (threshold
pivoting, PIVOT_GROWTH), the factors have a fixed pattern: W's own (the union of J's patterns over the
model's modes, and the diagonal) and its fill. For that case this module writes

- ``model_lu_factor(J, hd, W, inv_diag)``: W from J, and its factorisation without row swaps, only over
  that pattern. It returns 1, leaving W to the general factorisation (with partial pivoting), as soon
  as an entry below a pivot is more than PIVOT_GROWTH times larger in magnitude or a pivot is 0 or not
  finite; otherwise 0, with W's factors in place and inv_diag = 1 / U's diagonal.
- ``model_lu_solve(W, inv_diag, J, hd, b, scale, out)``: out = scale W^{-1} b over the full state,
  the passive states' rows (identity columns of W) included.

Each does the operations of solver_methods.c's general code (partial pivoting) in the same order,
less those on structural zeros (which change no finite result): where that code would swap no row,
the factors and the solutions are the same bit for bit.
"""

from __future__ import annotations

import re

import casadi as ca

#: threshold pivoting with diagonal preference: a pivot is kept while no entry below it is larger
#: than PIVOT_GROWTH times it in magnitude (the multipliers |l| <= PIVOT_GROWTH; a threshold u = 0.1
#: in Duff, Erisman & Reid's terms, as sparse direct solvers use); else the general code pivots
PIVOT_GROWTH = 10.0


def jacobian_entries(jacs: list[ca.Function]) -> set[tuple[int, int]]:
    """The (row, column) entries of J that may be non-zero in any of the model's modes."""
    out = set()
    for J in jacs:
        sp = J.sparsity_out(0)
        colind, row = sp.colind(), sp.row()
        out.update((row[k], c) for c in range(sp.size2()) for k in range(colind[c], colind[c + 1]))
    return out


def w_pattern(nz: set, active: list[int]) -> list[list[bool]]:
    """pattern[r][c]: W's entry (r, c) on the active block may be non-zero (rows, columns: active's order)."""
    return [[r == c or (active[r], active[c]) in nz for c in range(len(active))] for r in range(len(active))]


def passive_pattern(nz: set, n_x: int, active: list[int]) -> dict[int, list[int]]:
    """For each passive state: the positions in `active` of the columns its row of J may have."""
    passive = [i for i in range(n_x) if i not in active]
    return {p: [k for k, c in enumerate(active) if (p, c) in nz] for p in passive}


def factor_pattern(pattern: list[list[bool]]) -> list[list[bool]]:
    """The pattern of the LU factors (in place, no row swaps): W's with the fill of the elimination."""
    lu = [row[:] for row in pattern]
    na = len(lu)
    for c in range(na):
        for r in range(c + 1, na):
            if lu[r][c]:
                for k in range(c + 1, na):
                    lu[r][k] = lu[r][k] or lu[c][k]
    return lu


def lu_c(jacs: list[ca.Function], n_x: int, active: list[int]) -> str:
    """C source of model_lu_factor and model_lu_solve for this Jacobian pattern."""
    nz = jacobian_entries(jacs)
    pattern = w_pattern(nz, active)
    lu = factor_pattern(pattern)
    return "\n".join(["", *_factor_c(pattern, lu, n_x, active), "", *_solve_c(lu, passive_pattern(nz, n_x, active),
                                                                             n_x, active), ""])


def _w(r: int, c: int, na: int) -> str:
    """W's entry (r, c) on the active block (column-major)."""
    return f"W[{r + c * na}]"


def _factor_c(pattern: list[list[bool]], lu: list[list[bool]], n_x: int, active: list[int]) -> list[str]:
    """model_lu_factor: W = I - hd J (its structural zeros 0), then the elimination over the factors' pattern."""
    na = len(active)
    body = []
    for c in range(na):
        for r in range(na):
            j = f"J[{active[r] + active[c] * n_x}]"
            body.append(f"    {_w(r, c, na)} = " + ("1.0 - hd * " + j if r == c else
                                                     "0.0 - hd * " + j if pattern[r][c] else "0.0") + ";")
    for c in range(na):
        below = [r for r in range(c + 1, na) if lu[r][c]]
        right = [k for k in range(c + 1, na) if lu[c][k]]
        body.append(f"    pivot = {_w(c, c, na)};")
        body.append("    if (!(fabs(pivot) > 0.0) || !isfinite(pivot)) return 1;")
        body += [f"    if (fabs({_w(r, c, na)}) > {PIVOT_GROWTH!r} * fabs(pivot)) return 1;" for r in below]
        if below:
            body.append("    inv = 1.0 / pivot;")
        for r in below:
            updates = " ".join(f"{_w(r, k, na)} -= l * {_w(c, k, na)};" for k in right)
            body.append(f"    l = {_w(r, c, na)} * inv; {_w(r, c, na)} = l;"
                        + (f" if (l != 0.0) {{ {updates} }}" if updates else ""))
    body += [f"    inv_diag[{r}] = 1.0 / {_w(r, r, na)};" for r in range(na)]
    return ["int model_lu_factor(const double *J, double hd, double *W, double *inv_diag) {",
            *_declare(body, {"pivot": "double pivot", "inv": "double inv", "l": "double l"},
                      ("J", "hd", "W", "inv_diag")), *body, "    return 0;", "}"]


def _solve_c(lu: list[list[bool]], passive: dict[int, list[int]], n_x: int, active: list[int]) -> list[str]:
    """model_lu_solve: L y = b, U z = y (the sums in the general code's order), then W's passive rows."""
    na = len(active)
    body = []
    for r in range(na):                                   # L unit lower, sums in the columns' order
        terms = "".join(f" - {_w(r, c, na)} * z[{c}]" for c in range(r) if lu[r][c])
        body.append(f"    z[{r}] = b[{active[r]}]{terms};")
    for r in reversed(range(na)):                         # U, sums from the last column
        terms = "".join(f" - {_w(r, c, na)} * z[{c}]" for c in reversed(range(r + 1, na)) if lu[r][c])
        body.append(f"    z[{r}] = (z[{r}]{terms}) * inv_diag[{r}];" if terms
                    else f"    z[{r}] = z[{r}] * inv_diag[{r}];")
    body += [f"    out[{active[r]}] = z[{r}] * scale;" for r in range(na)]
    for p, cols in passive.items():                       # b + hd J[p, act] z
        terms = "".join(f" + hd * J[{p + active[k] * n_x}] * z[{k}]" for k in cols)
        body.append(f"    out[{p}] = (b[{p}]{terms}) * scale;" if terms else f"    out[{p}] = b[{p}] * scale;")
    return ["void model_lu_solve(const double *W, const double *inv_diag, const double *J, double hd,",
            "                    const double *b, double scale, double *out) {",
            *_declare(body, {"z": f"double z[{max(na, 1)}]"}, ("W", "inv_diag", "J", "hd")), *body, "}"]


def _declare(body: list[str], local: dict[str, str], parameters: tuple[str, ...]) -> list[str]:
    """The declarations (local: name -> its declaration) of the locals the body uses, and (void) for the
    parameters it does not (the code compiles without warnings for every pattern)."""
    def used(name: str) -> bool:
        return any(re.search(rf"\b{name}\b", line) for line in body)

    lines = [f"    {declaration};" for name, declaration in local.items() if used(name)]
    unused = [f"(void){name};" for name in parameters if not used(name)]
    return lines + ([f"    {' '.join(unused)}"] if unused else [])
