from meshtool.cli import entry

entry()
