"""`transvisdrone recipe run RECIPE --out RUNS_DIR`: run a training recipe's stages in order, skipping
finished ones, resuming a killed one, and end with the final weights (`engine.recipe`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .options import positive_float


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="run a training recipe (e.g. the shipped weights') stage by stage",
                              description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="recipe_command", metavar="ACTION", required=True)
    run_p = sub.add_parser("run", help="run the stages of a recipe YAML, then write the final weights")
    run_p.add_argument("recipe", type=Path, help="recipe YAML (e.g. configs/recipes/shipped/recipe.yaml)")
    run_p.add_argument("--out", type=Path, required=True,
                       help="runs folder: one run folder per stage, recipe-state.json, ship/ for the final weights")
    run_p.add_argument("--time-scale", type=positive_float, default=1.0, metavar="F",
                       help="shorten every stage by F in (0, 1]: training hours and epochs x F (at least 1 "
                            "epoch), scored frames x F; recorded in the state and the final weights (default 1)")
    run_p.add_argument("--dry-run", action="store_true", help="print the command lines, placeholders filled")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..cli import COMMANDS, main
    from ..engine.recipe import RecipeError, load_recipe
    from ..engine.recipe_runner import command_line, planned, run_recipe, ship_paths
    from ..engine.recipe_scale import check_time_scale

    scale = check_time_scale(args.time_scale)
    recipe = load_recipe(args.recipe, [c for c in COMMANDS if c != "recipe"])
    if args.dry_run:
        for path, how in recipe.inputs.items():
            print(f"# input {path}" + ("" if Path(path).exists() else f" (missing; made by: {how})"))
        for stage, command, _ in planned(recipe, args.out, scale):
            print(f"# {stage.name}\n{command_line(command)}")
        paths = ship_paths(recipe, args.out)
        print(f"# ship: {paths['weights']} and {paths['verifier']}, scored by {paths['metrics']}, "
              f"-> {args.out / 'ship'}")
        return 0
    try:
        state = run_recipe(recipe, args.out, scale, main)
    except RecipeError as err:
        print(f"transvisdrone recipe: error: {err} (state: {args.out / 'recipe-state.json'})", file=sys.stderr)
        return 1
    print(f"recipe {args.recipe} done in {state['seconds']:.1f} s: {args.out / 'ship'}")
    return 0
