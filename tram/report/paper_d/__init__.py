"""Paper D's reports (intention estimation at an intersection).

`reports`: Tables 3-4 and Figs. 5, 6, 8, registered as D3, D4, D5, D6, D8 (the module named
in its plug-in's report_modules (tram/plugins/paper_d.py); it imports `calibration` and `bounds`, which register
Dcal and Dbounds); `figures`: the numbers of Fig. 5 and the drawing of Fig. 6, whose episode
strip is `episode_strip`; `paper_values`: the thesis's Tables 3-4; `belief`: the particle
filter's intention quality (`tram report --belief`).
"""
