#!/usr/bin/env python3
"""ECSV files as astropy writes them, for src/catalog/tests_ecsv.rs (issue 15: an astropy-written
RefCat2 extract failed with "datatype entry 2 has no name").

Usage (from the crate root; astropy 8.0.3 was used): python3 tests/reference/ecsv_astropy.py
Writes tests/reference/ecsv/*.ecsv. Each holds the same three stars, so the test can assert
their values: RefCat2's column names (RA, Dec, pmra, dpmra, pmdec, dpmdec, Gaia; objid added), long descriptions (which astropy's YAML dumper wraps
over several header lines), a table meta block (an ordered map with nested lists and maps,
comments), a string column, a multidimensional column (astropy writes it as a JSON string
with a `subtype`), a masked value and, in the second file, the comma delimiter.
"""
from pathlib import Path

import numpy as np
from astropy.table import MaskedColumn, Table

OUT = Path(__file__).parent / "ecsv"


def table():
    t = Table()
    t.meta["refcat"] = "RefCat2 extract, cone r = 0.1 deg about (92.25, 24.33)"
    t.meta["query"] = {"ra": 92.25, "dec": 24.33, "radius_deg": 0.1, "filters": ["g", "r"]}
    t.meta["comments"] = ["Tonry et al. 2018", "epoch 2015.5: positions are at the Gaia DR2 epoch"]
    t["objid"] = np.array([10001, 10002, 10003], dtype=np.int64)
    t["RA"] = [92.2101234567, 92.25, 92.2899]
    t["RA"].unit = "deg"
    t["RA"].description = (
        "Right ascension of the source at the reference epoch 2015.5 in the ICRS, propagated by Gaia DR2 "
        "proper motions where known"
    )
    t["Dec"] = [24.3011, 24.33, 24.3599]
    t["Dec"].unit = "deg"
    t["Dec"].description = "Declination of the source at the reference epoch, ICRS, degrees"
    t["pmra"] = MaskedColumn([1.5, -2.25, 0.0], mask=[False, False, True], unit="mas / yr")
    t["pmdec"] = MaskedColumn([-3.0, 0.5, 0.0], mask=[False, False, True], unit="mas / yr")
    t["dpmra"] = MaskedColumn([0.5, 0.75, 0.0], mask=[False, False, True], unit="mas / yr")
    t["dpmdec"] = MaskedColumn([0.25, 0.5, 0.0], mask=[False, False, True], unit="mas / yr")
    t["Gaia"] = np.array([14.25, 15.5, 16.75], dtype=np.float32)
    t["Gaia"].description = "Gaia G magnitude (RefCat2's name for it)"
    t["name"] = ["star one", "star, two", 'star "three"']
    t["gr"] = np.array([[0.5, 0.25], [0.75, 0.5], [1.0, 0.75]])
    t["gr"].description = "g and r magnitudes relative to Gaia G"
    return t


if __name__ == "__main__":
    OUT.mkdir(exist_ok=True)
    t = table()
    t.write(OUT / "refcat2_meta.ecsv", format="ascii.ecsv", overwrite=True)
    t.write(OUT / "refcat2_meta_comma.ecsv", format="ascii.ecsv", delimiter=",", overwrite=True)
    del t.meta["comments"], t.meta["query"]
    t.write(OUT / "refcat2_small_meta.ecsv", format="ascii.ecsv", overwrite=True)
    for p in sorted(OUT.glob("*.ecsv")):
        print(p)
