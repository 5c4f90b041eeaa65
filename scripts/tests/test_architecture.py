"""docs/ARCHITECTURE.md against the workspace: every member has a row in the crate table,
every row names a crate that exists, each row's `uses` column is that crate's
`[dependencies]` on workspace crates, and every top-level folder the page names exists."""
import os
import re
import tomllib

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
PAGE = os.path.join(ROOT, "docs", "ARCHITECTURE.md")


def members():
    with open(os.path.join(ROOT, "Cargo.toml"), "rb") as f:
        return tomllib.load(f)["workspace"]["members"]


def package_folders():
    """Package name -> member folder."""
    out = {}
    for m in members():
        with open(os.path.join(ROOT, m, "Cargo.toml"), "rb") as f:
            out[tomllib.load(f)["package"]["name"]] = m
    return out


def uses(folder):
    """The workspace crates (as folders) in a member's [dependencies]."""
    with open(os.path.join(ROOT, folder, "Cargo.toml"), "rb") as f:
        deps = tomllib.load(f).get("dependencies", {})
    names = package_folders()
    return sorted(names[d] for d in deps if d in names)


def table():
    """The crate table's rows: folder -> the `uses` column's folders."""
    rows = {}
    with open(PAGE) as f:
        for line in f:
            m = re.match(r"\| `([\w-]+)/` \| ([^|]*) \|", line)
            if m:
                used = m.group(2).strip()
                # An item may carry a note in parentheses: "sim (optional: …)".
                items = re.sub(r"\([^)]*\)", "", used).split(",")
                rows[m.group(1)] = [] if used == "—" else sorted(u.strip() for u in items)
    return rows


def test_every_member_has_a_row_and_every_row_is_a_member():
    assert sorted(table()) == sorted(members())


def test_uses_column_matches_the_manifests():
    for folder, used in table().items():
        assert used == uses(folder), f"{folder}: page says {used}, Cargo.toml {uses(folder)}"


def test_folders_of_the_crates_section_exist():
    """The crates section (the table and "Outside the crates") names repository folders."""
    with open(PAGE) as f:
        text = f.read()
    section = text[text.index("## Crates"):text.index("## The data path")]
    named = set(re.findall(r"`((?:[\w-]+/)+)`", section))
    assert "bench/" in named and "docs/results/" in named
    missing = [n for n in named if not any(
        os.path.isdir(os.path.join(ROOT, base, n))
        for base in ["", *members(), *(os.path.join(m, "src") for m in members())])]
    assert not missing, f"folders the page names that do not exist: {missing}"
