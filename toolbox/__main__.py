from toolbox.cli import entry

entry()
