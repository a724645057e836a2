<robot name="r">

</robot>
