from odv.cli.main import run

run()
