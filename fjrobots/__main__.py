from fjrobots.cli import run

run()
