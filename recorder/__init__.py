"""UTSim recorder service: everything of a run, into one MCAP file.

Modules: ``schemas`` (protobuf schemas as MCAP stores them), ``mcap_file`` (the
chunked, indexed MCAP writer), ``pipeline`` (the writer thread), ``reading`` (reading
recordings back as typed records), ``garbage`` (dropped-sample accounting),
``service`` (RecorderConfig, main).
"""
