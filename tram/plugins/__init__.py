"""The built-in plug-ins: one declaration module per paper or shared family.

Each module binds `PLUGIN = tram.contract.plugins.Plugin(...)`: which modules register the
paper's env kinds, agent kinds and reports, its gymnasium ids and its counter-RNG blocks. tram
lists this package to find them, so adding a paper adds a file here and edits none.
"""
