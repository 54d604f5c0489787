"""The paper-arithmetic audit (CLAIMS.md "Paper arithmetic", issue 8).

The items, their recomputations and the ``A.arith.*`` claims live in
:mod:`theorems.paper_arithmetic`, so that imports run one way (verify.py → audits →
theorems → topogates, DESIGN.md); this module is the audit's entry point::

    python -m audits.paper_arithmetic [--json FILE] [--markdown FILE]
"""
from theorems.paper_arithmetic import main

if __name__ == "__main__":
    raise SystemExit(main())
