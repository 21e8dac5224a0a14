from rina_logs.cli import entry

entry()
