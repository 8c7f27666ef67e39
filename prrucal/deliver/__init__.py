"""Stage 4b, delivery: what a calibration gives the user and the controller.

- ``validate``: the calibration checked on held-out measurements
- ``orientation``: a 6-D probe's held-out orientation error
- ``compensate``: the compensation table (corrected setpoints on a grid or at poses);
  ``table_text`` writes it as YAML and CSV
- ``interpolation``: trilinear look-up in a regular (z, α, β) table
- ``controller``: what the controller does with a grid table (``ik --compensation``), and
  the strict reader of that table
- ``report``: the self-contained HTML report; ``report_plots`` draws its figures with
  matplotlib (imported by the report only), ``report_html`` holds its HTML pieces,
  ``report_parameters`` its parameter sections and appendix
- ``acceptance``: the verdict of a measurement against the acceptance limits

Builds on the model, the measurement and the fit; never on plan.
"""
