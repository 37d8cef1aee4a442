from sysid.cli import console

console()
