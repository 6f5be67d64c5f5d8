"""`foosball bench tracker --footage DIR`: the ball detector on labelled real footage.

The work is foosball_evaluation.labelled_footage's; this prints it and turns bad input (a
missing directory, one without labelled frames, a missing calibration) into exit code 2.
"""

from __future__ import annotations

import argparse
import sys

from foosball_core.table import Table


def report(args: argparse.Namespace, table: Table) -> int:
    from foosball_evaluation.labelled_footage import (
        FootageError,
        format_report,
        run_labelled,
        write_outcomes,
    )

    try:
        result = run_labelled(args.footage, table, args.mode, args.detector,
                              args.vision_config, args.calibration, args.ball_diameter_px,
                              args.ball_class, args.player_class, args.fps, args.model,
                              args.max_frames)
    except (FootageError, ValueError, FileNotFoundError) as error:
        print(f'foosball bench tracker: {error}', file=sys.stderr)
        return 2
    print(format_report(result))
    if args.outcomes:
        print(f'outcomes per frame: {write_outcomes(result, args.outcomes)}')
    return 0
