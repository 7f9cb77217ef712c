"""``usdbody samples``: the bundled sample assets by name, and where they are."""

from __future__ import annotations

NAME = "samples"
HELP = "list the bundled sample assets (template, example sets, motions, MakeHuman subset) and their paths"
DESCRIPTION = """List the sample assets that ship with usdbody, or print one sample's path. Wherever a
command takes an input file, a sample's name works too (a file of that name in the current folder
wins), so these run from any folder after a plain `pip install`:

  usdbody fit --template template --examples examples_female --out model.usdc
  usdbody animate person.usda --animation walk --out person_walk.usda

The samples are the installed copy of the repository's sample_assets/ (or, in a clone or an
editable install, that folder itself; $USDBODY_SAMPLES overrides both).

examples:
  usdbody samples
  usdbody samples walk          # prints the path only, for scripts
  usdbody samples --json"""


def add_arguments(p):
    from ..jsonout import add_json_argument

    p.add_argument("name", nargs="?", metavar="NAME", help="print only this sample's path")
    add_json_argument(p)


def run(args) -> int:
    from .. import samples

    folder = samples.sample_dir()
    if args.name:
        path = samples.sample_path(args.name)
        if args.json:
            from ..jsonout import print_json

            print_json("samples", folder=str(folder), samples=[_record(samples, args.name)])
        else:
            print(path)
        return 0
    if args.json:
        from ..jsonout import print_json

        print_json("samples", folder=str(folder), samples=[_record(samples, s.name) for s in samples.SAMPLES])
        return 0
    print(f"sample assets in {folder}:")
    width = max(len(s.name) for s in samples.SAMPLES)
    for s in samples.SAMPLES:
        print(f"  {s.name:<{width}}  {s.description}")
        print(f"  {'':<{width}}  {samples.sample_path(s.name)}")
    return 0


def _record(samples, name):
    s = next(x for x in samples.SAMPLES if x.name == name)
    return {"name": s.name, "path": str(samples.sample_path(name)), "description": s.description}
