"""How a process of the package stops: signals as an exception (the tools), the parent's death."""
