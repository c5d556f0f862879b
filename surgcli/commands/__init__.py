"""Typer wrappers, one module per command. Each parses options, calls a library
function and renders its result; none holds logic of its own."""
