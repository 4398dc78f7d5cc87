this is not XML <robot name="broken"
