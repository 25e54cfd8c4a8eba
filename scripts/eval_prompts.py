"""`coego eval-prompts` as a script: python scripts/eval_prompts.py --help"""

import sys

from coego_voice.evaluation.cli import eval_main

if __name__ == "__main__":
    sys.exit(eval_main())
